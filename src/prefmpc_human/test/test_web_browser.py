"""End to end in a real headless Chromium: the page shows both plots, a click and a key answer
the learner's pending Compare requests, and the page updates live (no reload)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support import expected_conditions as ec
from selenium.webdriver.support.ui import WebDriverWait

from human_helpers import Learner, Spinner, cartpole_request, human_node
from prefmpc_msgs.srv import Compare
from ros_helpers import spin_until

ARTIFACTS = Path(__file__).resolve().parents[3] / "artifacts"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1100",
)


@pytest.fixture
def browser():
    """Debian's chromium driven by its chromedriver (required: no browser, no pass)."""
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    with tempfile.TemporaryDirectory(prefix="prefmpc-chromium-") as profile:
        options.add_argument(f"--user-data-dir={profile}")
        driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
        try:
            yield driver
        finally:
            driver.quit()


def _wait_done(future, timeout: float = 20.0):
    deadline = time.monotonic() + timeout
    while not future.done():
        assert time.monotonic() < deadline, "the learner got no label"
        time.sleep(0.02)
    return future.result()


def test_a_click_on_the_page_is_the_label_the_learner_receives(
    executor, ros_context, tmp_path, browser
):
    human, learner = human_node(ros_context, tmp_path / "q.jsonl", web=True), Learner(ros_context)
    executor.add_node(human)
    executor.add_node(learner)
    assert human.url.startswith("http://127.0.0.1:")
    spin_until(executor, learner.compare.service_is_ready)
    first = learner.ask("web-q1")
    spin_until(executor, lambda: "web-q1" in human.store.pending)

    with Spinner(executor):
        browser.get(human.url)
        wait = WebDriverWait(browser, 20)
        wait.until(ec.text_to_be_present_in_element((By.ID, "query-id"), "web-q1"))
        for plot in ("first-y", "first-u", "second-y", "second-u"):
            wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, f"#{plot} .main-svg")))
        assert (
            "0 answered of a budget of 5, 1 pending"
            in browser.find_element(By.ID, "progress-text").text
        )
        ARTIFACTS.mkdir(exist_ok=True)
        shot = ARTIFACTS / "human_page.png"
        assert browser.save_screenshot(str(shot))
        print(f"screenshot: {shot}")

        browser.find_element(By.ID, "comment").send_keys("right settles sooner")
        browser.find_element(By.ID, "answer-second").click()
        response = _wait_done(first)
        assert response.preferred == Compare.Response.PREFER_SECOND
        assert (response.answered_by, response.comment) == ("human:web", "right settles sooner")
        wait.until(ec.visibility_of_element_located((By.ID, "idle")))
        row = browser.find_element(By.CSS_SELECTOR, "#answered tr.answer").text
        assert row.split()[:2] == ["web-q1", "second"]

        second = learner.ask("web-q2", seed=2)  # arrives live on the open page
        wait.until(ec.text_to_be_present_in_element((By.ID, "query-id"), "web-q2"))
        browser.find_element(By.TAG_NAME, "body").send_keys("t")
        assert _wait_done(second).preferred == Compare.Response.TIE
    assert list(human.store.answered) == ["web-q1", "web-q2"]


def test_with_a_token_the_page_works_and_without_it_shows_nothing(
    executor, ros_context, tmp_path, browser
):
    token = "browser-test-token-0123456789"
    human = human_node(ros_context, tmp_path / "q.jsonl", web=True, token=token)
    learner = Learner(ros_context)
    executor.add_node(human)
    executor.add_node(learner)
    assert human.url.endswith(f"/?token={token}")
    spin_until(executor, learner.compare.service_is_ready)
    asked = learner.ask("tok-q1")
    spin_until(executor, lambda: "tok-q1" in human.store.pending)

    with Spinner(executor):
        browser.get(human.url.split("?")[0])
        assert "a token is required" in browser.find_element(By.TAG_NAME, "body").text
        browser.get(human.url)  # the events stream and the answer carry the token
        wait = WebDriverWait(browser, 20)
        wait.until(ec.text_to_be_present_in_element((By.ID, "query-id"), "tok-q1"))
        browser.find_element(By.ID, "answer-first").click()
        response = _wait_done(asked)
    assert (response.preferred, response.answered_by) == (
        Compare.Response.PREFER_FIRST,
        "human:web",
    )


def test_the_page_shows_the_plants_names_units_and_where_a_run_fell(
    executor, ros_context, tmp_path, browser
):
    human = human_node(ros_context, tmp_path / "q.jsonl", web=True, model="cartpole")
    learner = Learner(ros_context)
    executor.add_node(human)
    executor.add_node(learner)
    spin_until(executor, learner.compare.service_is_ready)
    learner.compare.call_async(cartpole_request("cp-q1"))
    spin_until(executor, lambda: "cp-q1" in human.store.pending)
    fell = human.page_state()["current"]["first"]["left_region_step"]

    with Spinner(executor):
        browser.get(human.url)
        wait = WebDriverWait(browser, 20)
        wait.until(ec.text_to_be_present_in_element((By.ID, "query-id"), "cp-q1"))
        for plot in ("first-y", "first-u", "second-y", "second-u"):
            wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, f"#{plot} .main-svg")))
        legend = browser.find_element(By.ID, "first-y").text
        assert "cart [m]" in legend
        assert "pole [rad]" in legend
        assert "force [N]" in browser.find_element(By.ID, "second-u").text
        name = browser.find_element(By.ID, "first-name").text
        assert f"left the recoverable region at step {fell}" in name
        assert "left the recoverable region" not in browser.find_element(By.ID, "second-name").text
        ARTIFACTS.mkdir(exist_ok=True)
        assert browser.save_screenshot(str(ARTIFACTS / "human_page_cartpole.png"))
