"""A person labels a whole run on the page, as `prefmpc run --labeler human` starts it: the real
learner, plant, MPC and recorder in this process, the human node in its own, headless Chromium
clicking. One answer is taken back with the undo button; the run completes with the pair asked
again, the panel shows the published controller beside the best C^0, and the end of the run
names the summary, the recording and the replay command."""

from __future__ import annotations

import json
import socket
import tempfile
import threading
import time
import urllib.request

import pytest
from rosbags.highlevel import AnyReader
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support import expected_conditions as ec
from selenium.webdriver.support.ui import WebDriverWait

from prefmpc_bringup.graph_run import RunSettings, run_in_process
from prefmpc_bringup.typestore import rosbags_type
from prefmpc_common import names

SIZES = {"iterations": 2, "n_pool": 8, "n_initial": 4, "n_eval": 2, "n_controllers": 3}


@pytest.fixture
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--window-size=1024,900"):
        options.add_argument(flag)
    with tempfile.TemporaryDirectory(prefix="prefmpc-chromium-") as profile:
        options.add_argument(f"--user-data-dir={profile}")
        driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
        try:
            yield driver
        finally:
            driver.quit()


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_person_labels_a_run_on_the_page_and_undoes_a_mistake(tmp_path, browser):
    port = free_port()
    settings = RunSettings(
        out=tmp_path, labeler="human",
        overrides={"learner": SIZES, "human": {"port": port, "label_budget": 7}},
    )  # fmt: skip
    result: dict = {}
    runner = threading.Thread(
        target=lambda: result.update(summary=run_in_process(settings, lambda s: None)),
        daemon=True,
    )
    runner.start()
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 120
    while True:
        try:
            urllib.request.urlopen(url + "api/state", timeout=1).read()
            break
        except OSError:
            assert runner.is_alive(), "the run stopped before its page came up"
            assert time.monotonic() < deadline, "no labelling page"
            time.sleep(0.2)
    browser.get(url)
    wait = WebDriverWait(browser, 60)
    undone, last, clicks = False, "", 0
    while runner.is_alive() and time.monotonic() < deadline + 300:
        if browser.find_element(By.ID, "final").is_displayed():
            break
        shown = browser.find_element(By.ID, "query-id").text
        if not browser.find_element(By.ID, "query").is_displayed() or shown == last:
            time.sleep(0.05)
            continue
        browser.find_element(By.ID, "answer-first" if clicks % 2 else "answer-second").click()
        last, clicks = shown, clicks + 1
        if clicks == 2 and not undone:  # a mistake: take it back at once
            wait.until(lambda b: b.find_element(By.ID, "undo").is_enabled())
            browser.find_element(By.ID, "undo").click()
            wait.until(ec.text_to_be_present_in_element((By.ID, "notice"), "Withdrawn"))
            undone = True
    runner.join(timeout=120)
    summary = result["summary"]
    [withdrawal] = summary["withdrawals"]
    assert withdrawal["query_id"] == "pool/seed0/pair1"
    assert withdrawal["requested_by"] == "human:web"
    assert summary["metrics"]["n_labels"] == SIZES["n_initial"] + SIZES["iterations"]
    assert summary["counts"]["labels"] == summary["metrics"]["n_labels"] + 1  # pair 1 twice
    wait.until(ec.visibility_of_element_located((By.ID, "final")))
    final = browser.find_element(By.ID, "final").text
    assert str(tmp_path / "summary.json") in final
    assert f"prefmpc replay {tmp_path / 'bag'}" in final
    assert "Your controller:" in final
    assert (
        browser.find_element(By.ID, "published-name").text
        == summary["history"][-1]["controller_id"]
    )
    assert browser.find_element(By.ID, "reference-name").text.startswith("c")
    assert "agreement" in browser.find_element(By.ID, "measure").text
    rows = browser.find_elements(By.CSS_SELECTOR, "#answered tr.withdrawn")
    assert len(rows) == 1
    assert "pool/seed0/pair1/r1" in rows[0].text
    assert (
        json.loads((tmp_path / "summary.json").read_text())["withdrawals"]
        == (summary["withdrawals"])
    )
    # the withdrawal, asked and answered, is in the recording
    topic = names.service_events(names.WITHDRAW_SERVICE)
    with AnyReader([tmp_path / "bag"]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        events = [
            reader.deserialize(raw, rosbags_type(c.msgtype))
            for c, _, raw in reader.messages(connections=connections)
        ]
    requests = [e.request[0].query_id for e in events if len(e.request)]
    replies = [
        (e.response[0].accepted, e.response[0].requery_id) for e in events if len(e.response)
    ]
    assert "pool/seed0/pair1" in requests
    assert (True, "pool/seed0/pair1/r1") in replies
