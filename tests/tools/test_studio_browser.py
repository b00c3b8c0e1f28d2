"""The studio in a real browser: headless Chromium driven by selenium through the page's own controls.

Needs Debian's ``chromium`` and ``chromium-driver`` (``make test`` installs them) and selenium (the
``studio`` extra). The system chromedriver is used, so selenium downloads nothing.
"""

from __future__ import annotations

import shutil
import threading
from pathlib import Path

import pytest

from tools.fly import Scenario, fly
from tools.studio.engine import WATCHER_GRACE_S, Bench
from tools.studio.server import make_server

CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
OUT = Path(__file__).resolve().parents[2] / "out"

selenium = pytest.importorskip("selenium", reason="selenium is not installed (pip install -e '.[studio]')")
if not (shutil.which(CHROMIUM) and shutil.which(DRIVER)):
    pytest.skip(
        f"no browser: {CHROMIUM} and {DRIVER} are needed (apt-get install chromium chromium-driver; "
        "`make test` does it as root)",
        allow_module_level=True,
    )

from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

pytestmark = pytest.mark.loopback


@pytest.fixture
def studio(tmp_path):
    server = make_server(Bench(tmp_path / "studio"), "127.0.0.1", 0)
    t = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05})
    t.start()
    yield server
    server.shutdown_all()
    t.join(timeout=10)


@pytest.fixture
def browser():
    o = Options()
    o.binary_location = CHROMIUM
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1500,1020",
    ):
        o.add_argument(a)
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    yield d
    d.quit()


def text(d, element_id: str) -> str | None:
    """An element's text, read in one go (the page redraws its tables with every frame)."""
    return d.execute_script(
        "const e = document.getElementById(arguments[0]); return e && e.innerText", element_id
    )


def open_page(d, server) -> None:
    d.get(server.url)
    WebDriverWait(d, 30).until(
        lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1"
    )


def test_a_flight_in_the_page_shows_the_metrics_tools_fly_returns(studio, browser, tmp_path):
    d = browser
    open_page(d, studio)
    Select(d.find_element(By.ID, "in_terrain")).select_by_value("double_step")
    Select(d.find_element(By.ID, "in_planner")).select_by_value("cubic")
    Select(d.find_element(By.ID, "speed")).select_by_value("0")
    d.find_element(By.ID, "start").click()
    WebDriverWait(d, 180).until(lambda d: "ended" in text(d, "job"))
    ref = fly(Scenario(terrain="double_step", planner="cubic"), out_dir=tmp_path / "fly")
    m = ref.metrics
    assert text(d, "m-0-result") == "completed"
    shown = {
        "rms_err": (m["rms_err"], 3),
        "min_clear": (m["min_clear"], 2),
        "distance_m": (m["distance_m"], 1),
        "mean_speed": (m["mean_speed_mps"], 2),
        "energy": (m["energy"], 1),
    }
    for key, (value, digits) in shown.items():
        cell = d.find_element(By.ID, f"m-0-{key}")
        assert cell.text == f"{value:.{digits}f}", key
        assert float(cell.get_attribute("data-value")) == pytest.approx(value, rel=1e-12), key
    assert "qp" not in text(d, "run-0")  # the method picked in the page flew
    assert text(d, "run-0").startswith("cubic+mpc")
    d.execute_script("window.scrollTo(0, 0)")
    OUT.mkdir(exist_ok=True)
    d.save_screenshot(str(OUT / "studio.png"))
    # Save in the page: download links to the CLI's files
    d.find_element(By.ID, "save").click()
    WebDriverWait(d, 60).until(lambda d: d.find_elements(By.CSS_SELECTOR, "#downloads a"))
    links = {a.text for a in d.find_elements(By.CSS_SELECTOR, "#downloads a")}
    assert "report.png" in links and any(x.endswith("-truth.mcap") for x in links)
    # Replay the saved flight from its MCAP logs: the same panels, the same numbers at the end
    rms = text(d, "m-0-rms_err")
    d.find_element(By.ID, "replay_btn").click()
    WebDriverWait(d, 120).until(lambda d: text(d, "job").startswith("replay: cubic+mpc"))
    WebDriverWait(d, 120).until(lambda d: "ended" in text(d, "job"))
    assert text(d, "m-0-rms_err") == rms


def test_bad_input_is_a_message_in_the_page(studio, browser, tmp_path):
    d = browser
    open_page(d, studio)
    bad = tmp_path / "bad.csv"
    bad.write_text("distance,height\n0,0\n")
    d.find_element(By.ID, "upload").send_keys(str(bad))
    msg = d.find_element(By.ID, "message")
    WebDriverWait(d, 30).until(lambda d: "uploaded terrain" in msg.text)
    assert "bad.csv" in msg.text and "missing column 'distance_m'" in msg.text
    assert msg.get_attribute("class") == "error"
    # Stop mid-flight: the flight ends as failed, not with good-looking numbers
    Select(d.find_element(By.ID, "speed")).select_by_value("1")
    d.find_element(By.ID, "start").click()
    WebDriverWait(d, 30).until(lambda d: text(d, "m-0-result") == "flying (live)")
    d.find_element(By.ID, "start").click()  # a second Start while flying
    WebDriverWait(d, 30).until(lambda d: "already running" in msg.text)
    d.find_element(By.ID, "stop").click()
    WebDriverWait(d, 30).until(lambda d: "ended" in text(d, "job"))
    assert text(d, "m-0-result").startswith("FAILED: stopped from the page")
    # a tab closed mid-flight: the server stops the flight, nothing keeps flying
    d.find_element(By.ID, "start").click()
    WebDriverWait(d, 30).until(lambda d: text(d, "m-0-result") == "flying (live)")
    d.get("about:blank")
    bench = studio.bench
    bench._thread.join(timeout=WATCHER_GRACE_S + 30)
    assert not bench.busy()
    assert "the tab was closed" in bench.last["results"][0]["problems"][0]


def test_the_field_in_the_page_shows_the_height_map_and_survey_flights_numbers(studio, browser):
    """Fly the field from the page's own controls: the numbers shown are tools.survey_flight's, the height
    map is drawn (the screenshot of the docs: out/studio-field.png)."""
    from tools.studio.survey import SurveyScenario
    from tools.survey_flight import fly_companion

    d = browser
    open_page(d, studio)
    Select(d.find_element(By.ID, "sv_field")).select_by_value("hillside")
    Select(d.find_element(By.ID, "sv_who")).select_by_value("companion")
    small = {"lines": 4, "length_m": 40, "spacing_m": 10, "wind_mps": 5, "wind_from_deg": 270}
    for k, v in small.items():  # the sliders, as a user drags them
        d.execute_script(
            "const e = document.getElementById(arguments[0]); e.value = arguments[1];"
            "e.dispatchEvent(new Event('input'))",
            "sv_" + k,
            v,
        )
    Select(d.find_element(By.ID, "speed")).select_by_value("0")
    d.find_element(By.ID, "survey_btn").click()
    WebDriverWait(d, 180).until(lambda d: "ended" in text(d, "job"))
    assert text(d, "job").startswith("survey: companion (position, ardupilot) over hillside")
    assert d.find_element(By.ID, "panels").get_attribute("hidden") is not None  # the field's panels instead
    assert d.find_element(By.ID, "fieldpanels").get_attribute("hidden") is None
    ref = fly_companion(SurveyScenario(**small).pattern(), wind="5@270", field_spec="hillside", seed=1)
    t = ref.metrics["total"]
    assert text(d, "s-0-result") == "completed"
    for key, digits in (("clearance_rms_m", 3), ("lowest_clearance_m", 2), ("mean_speed_mps", 2)):
        cell = d.find_element(By.ID, f"s-0-{key}")
        assert cell.text == f"{t[key]:.{digits}f}", key
        assert float(cell.get_attribute("data-value")) == pytest.approx(t[key], rel=1e-12), key
    assert text(d, "s-0-lines") == "4 of 4"
    # the height map is drawn: the hillside's colours differ from its low (east) to its high (west) side
    west, east = d.execute_script(
        "const c = document.getElementById('fieldmap').getContext('2d'), [x, y, w, h] = job.mapRect;"
        "const px = (u) => Array.from(c.getImageData(Math.round(u), Math.round(y + h / 2), 1, 1).data);"
        "return [px(x + 4), px(x + w - 4)]"
    )
    assert west != east and west[3] == 255 and east[3] == 255
    d.execute_script("window.scrollTo(0, 0)")
    OUT.mkdir(exist_ok=True)
    d.save_screenshot(str(OUT / "studio-field.png"))
