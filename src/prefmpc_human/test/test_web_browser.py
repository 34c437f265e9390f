"""End to end in a real headless Chromium: the page shows both plots, a click and a key answer
the learner's pending Compare requests, and the page updates live (no reload); an answer is
taken back with the undo button, its key or the history; every control is reached by the
keyboard with a visible focus; the layout holds at 1024 px; the panel shows what the answers
bought and, at the end, where the run is."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support import expected_conditions as ec
from selenium.webdriver.support.ui import WebDriverWait

from human_helpers import NU, NX, Learner, Spinner, cartpole_request, human_node, trajectory
from prefmpc_common import names, qos
from prefmpc_human.palette import NORM, SERIES
from prefmpc_msgs.msg import LearnerProgress, ObjectiveParams
from prefmpc_msgs.srv import Answer, Compare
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


@pytest.fixture
def page(executor, ros_context, tmp_path, browser):
    """A human node with its page, a stand-in learner with two queries answered and one
    pending, and the browser on the page."""
    human = human_node(ros_context, tmp_path / "q.jsonl", web=True, recording="/runs/r1/bag")
    learner = Learner(ros_context)
    executor.add_node(human)
    executor.add_node(learner)
    spin_until(executor, learner.compare.service_is_ready)
    spin_until(executor, human.withdraw_client.service_is_ready)
    for seed, (qid, choice) in enumerate(
        (("a1", Answer.Request.FIRST), ("a2", Answer.Request.TIE))
    ):
        asked = learner.ask(qid, seed=seed + 1)
        spin_until(executor, lambda qid=qid: qid in human.store.pending)
        spin_until(executor, learner.reply(qid, choice).done)
        spin_until(executor, asked.done)
    pending = learner.ask("p3", seed=3)
    spin_until(executor, lambda: "p3" in human.store.pending)
    with Spinner(executor):
        browser.get(human.url)
        WebDriverWait(browser, 20).until(
            ec.text_to_be_present_in_element((By.ID, "query-id"), "p3")
        )
        yield human, learner, browser, pending


def test_undo_and_withdraw_from_the_history_reach_the_learner(page):
    human, learner, browser, _ = page
    wait = WebDriverWait(browser, 20)
    undo = browser.find_element(By.ID, "undo")
    assert undo.is_enabled()
    assert "a2" in undo.get_attribute("title")  # the last answer
    undo.click()
    wait.until(ec.text_to_be_present_in_element((By.ID, "notice"), "Withdrawn: a2"))
    assert "asks that pair again as a2/r1" in browser.find_element(By.ID, "notice").text
    assert [r.query_id for r in learner.withdrawals] == ["a2"]
    assert learner.withdrawals[0].requested_by == "human:web"
    wait.until(lambda b: "withdrawn" in b.find_element(By.CSS_SELECTOR, "#answered tr").text)
    rows = browser.find_elements(By.CSS_SELECTOR, "#answered tr.answer")
    assert rows[0].get_attribute("class") == "answer withdrawn"  # a2, newest first
    assert "asked again as a2/r1" in rows[0].text
    # any answer of the run, from its row; the key u takes the last one that stands
    learner.refusal = "too late: the learner has fitted for the last time"
    browser.find_element(By.CSS_SELECTOR, "#answered tr.answer button").click()
    wait.until(ec.text_to_be_present_in_element((By.ID, "reason"), "too late"))
    assert list(human.store.answered) == ["a1"]  # refused: it stands
    learner.refusal = ""
    browser.find_element(By.TAG_NAME, "body").send_keys("u")
    wait.until(ec.text_to_be_present_in_element((By.ID, "notice"), "Withdrawn: a1"))
    assert [r.query_id for r in learner.withdrawals] == ["a2", "a1", "a1"]
    assert human.store.answered == {}
    wait.until(lambda b: not b.find_element(By.ID, "undo").is_enabled())


def _focus_ring(browser) -> tuple[str, float]:
    style = browser.execute_script(
        "const s = getComputedStyle(document.activeElement);"
        "return [s.outlineStyle, parseFloat(s.outlineWidth)];"
    )
    return style[0], style[1]


def test_every_control_is_reached_by_the_keyboard_and_shows_its_focus(page):
    _, _, browser, _ = page
    controls = browser.execute_script(
        "return [...document.querySelectorAll('button, input')]"
        ".filter((e) => !e.disabled && e.offsetParent !== null).map((e) => e.id);"
    )
    assert {"answer-first", "answer-second", "answer-tie", "answer-skip", "comment", "undo",
            "withdraw-0", "withdraw-1"} <= set(controls)  # fmt: skip
    body = browser.find_element(By.TAG_NAME, "body")
    reached = []
    for _ in range(3 * len(controls)):
        ActionChains(browser).send_keys(Keys.TAB).perform()
        focused = browser.execute_script("return document.activeElement.id")
        if focused in controls and focused not in reached:
            reached.append(focused)
            outline, width = _focus_ring(browser)
            assert outline != "none", f"{focused}: no visible focus"
            assert width >= 2.0, f"{focused}: a focus ring of {width} px"
    assert set(reached) == set(controls)
    body.click()


def test_the_page_works_at_1024_px_wide(page):
    _, _, browser, _ = page
    browser.set_window_size(1024, 768)
    WebDriverWait(browser, 10).until(lambda b: b.execute_script("return window.innerWidth") <= 1024)
    time.sleep(0.5)  # plotly's resize
    sizes = browser.execute_script(
        "const r = (id) => document.getElementById(id).getBoundingClientRect();"
        "return {scroll: document.documentElement.scrollWidth,"
        " client: document.documentElement.clientWidth,"
        " left: r('first-y').right, right: r('second-y').left,"
        " buttons: Math.max(...[...document.querySelectorAll('#query button, #comment')]"
        "   .map((e) => e.getBoundingClientRect().right))};"
    )
    assert sizes["scroll"] <= sizes["client"], "the page scrolls sideways at 1024 px"
    assert sizes["left"] <= sizes["right"], "the two sides overlap"
    assert sizes["buttons"] <= sizes["client"]
    ARTIFACTS.mkdir(exist_ok=True)
    assert browser.save_screenshot(str(ARTIFACTS / "human_page_1024.png"))


def test_the_band_is_the_labellers_and_the_lines_are_the_palettes(page):
    _, _, browser, _ = page
    caption = browser.find_element(By.ID, "band-caption").text
    assert "||y||_2 <= 0.05" in caption
    strokes = browser.execute_script(
        "return [...document.querySelectorAll('#first-y path.js-line')]"
        ".map((p) => getComputedStyle(p).stroke);"
    )
    drawn = {tuple(int(v) for v in s[s.index("(") + 1 : -1].split(",")) for s in strokes}
    expected = {tuple(int(c[i : i + 2], 16) for i in (1, 3, 5)) for c in (*SERIES[:3], NORM)}
    assert drawn == expected  # the colours test_palette checks are the ones drawn


def test_what_the_answers_bought_and_the_end_of_the_run(page):
    _, learner, browser, _ = page
    wait = WebDriverWait(browser, 20)
    assert "No controller learned yet" in browser.find_element(By.ID, "bought-text").text
    progress = learner.create_publisher(
        LearnerProgress, names.LEARNER_PROGRESS_TOPIC, qos.LATCHED_QOS
    )
    theta = ObjectiveParams(
        version=7, nx=NX, nu=NU, q=np.eye(NX).ravel().tolist(), r=(2 * np.eye(NU)).ravel().tolist(),
        p=np.eye(NX).ravel().tolist(), iteration=2, controller="pool/k2/fit",
    )  # fmt: skip
    msg = LearnerProgress(
        strategy="pool", theta=theta, showcase_state="e0",
        published=trajectory(5, "pool/k2/fit"), reference=trajectory(6, "c3"),
        reference_rule="Best of C^0: most wins.", measure="agreement",
        measure_caption="answers predicted", measure_iterations=[1, 2],
        measure_values=[0.5, 0.75], measure_counts=[1, 2],
    )  # fmt: skip
    progress.publish(msg)
    wait.until(ec.text_to_be_present_in_element((By.ID, "bought-text"), "pool/k2/fit"))
    for plot in ("published-y", "reference-y", "measure"):
        wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, f"#{plot} .main-svg")))
    assert browser.find_element(By.ID, "reference-name").text == "c3"
    assert not browser.find_element(By.ID, "final").is_displayed()
    msg.done, msg.summary_path = True, "/runs/r1/summary.json"
    progress.publish(msg)
    wait.until(ec.visibility_of_element_located((By.ID, "final")))
    final = browser.find_element(By.ID, "final").text
    assert "pool/k2/fit (theta v7)" in final
    assert "R = diag(2.00, 2.00)" in final
    assert "/runs/r1/summary.json" in final
    assert "prefmpc replay /runs/r1/bag" in final
    assert not browser.find_element(By.ID, "undo").is_enabled()  # the run is over
    ARTIFACTS.mkdir(exist_ok=True)
    assert browser.save_screenshot(str(ARTIFACTS / "human_page_done.png"))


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
