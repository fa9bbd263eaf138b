"""The built documentation site, opened from disk in a real headless browser
(Debian's chromium, driven over the DevTools protocol on a pipe): every page's
equations are typeset by the MathJax the site ships (no raw TeX left), its images
load, search answers, and no page asks for anything outside the site."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
if BROWSER is None:
    pytestmark = [pytest.mark.slow, pytest.mark.skip(reason="no chromium (.ci/run installs Debian's chromium)")]

# every page once MathJax has typeset it (or at once, on a page without it): the
# arithmatex elements left untypeset, the typeset ones, and each image's state
_PAGE = """new Promise(done => {
  const report = () => done(JSON.stringify({
    raw: [...document.querySelectorAll('.arithmatex')].filter(e => !e.querySelector('mjx-container'))
           .map(e => e.textContent.slice(0, 80)),
    math: document.querySelectorAll('.arithmatex mjx-container').length,
    images: [...document.images].map(i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0]),
  }));
  const typeset = () => (window.MathJax && MathJax.startup && MathJax.startup.promise) ?
    MathJax.startup.promise.then(() => MathJax.typesetPromise ? MathJax.typesetPromise() : null).then(report)
    : report();
  if (document.readyState === 'complete') typeset(); else window.addEventListener('load', typeset);
})"""

# the search box given a query; the number of results once the index answers (10 s at most)
_SEARCH = """new Promise(done => {
  const box = document.querySelector('input.md-search__input');
  let tries = 0;
  const ask = () => {
    box.value = %s;
    box.dispatchEvent(new Event('input', {bubbles: true}));
    box.dispatchEvent(new KeyboardEvent('keyup', {bubbles: true, key: 'a'}));
    setTimeout(() => {
      const n = document.querySelectorAll('.md-search-result__item').length;
      if (n > 0 || ++tries >= 20) done(n); else ask();
    }, 500);
  };
  box.focus();
  ask();
})"""


class Browser:
    """Headless chromium on a DevTools pipe (file descriptors 3 and 4): one page,
    navigated and evaluated in turn, every request it sends recorded."""

    def __init__(self, profile):
        r_in, self._w = os.pipe()  # chromium reads its commands on fd 3
        self._r, w_out = os.pipe()  # and writes its answers on fd 4
        cmd = (f"exec {BROWSER} --headless --no-sandbox --disable-gpu --remote-debugging-pipe --no-first-run "
               f"--user-data-dir={profile} about:blank 3<&{r_in} 4>&{w_out}")
        self._proc = subprocess.Popen(["bash", "-c", cmd], pass_fds=(r_in, w_out), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)
        os.close(r_in)
        os.close(w_out)
        self._buf, self._id, self.events, self._session = b"", 0, [], None
        target = self._call("Target.createTarget", url="about:blank")["targetId"]
        self._session = self._call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        self._call("Network.enable")
        self._call("Page.enable")

    def _call(self, method, **params):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if self._session:
            msg["sessionId"] = self._session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                chunk = os.read(self._r, 1 << 16)
                if not chunk:
                    raise RuntimeError("chromium closed its DevTools pipe")
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            m = json.loads(raw)
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m["result"]
            self.events.append(m)

    def evaluate(self, js):
        out = self._call("Runtime.evaluate", expression=js, awaitPromise=True, returnByValue=True)
        return out["result"]["value"]

    def open(self, url):
        self._call("Page.navigate", url=url)
        return json.loads(self.evaluate(_PAGE))

    def requests(self):
        return [e["params"]["request"]["url"] for e in self.events if e.get("method") == "Network.requestWillBeSent"]

    def close(self):
        self._proc.kill()
        self._proc.wait()


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)], cwd=ROOT,
                   check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    b = Browser(tmp_path_factory.mktemp("profile"))
    yield b
    b.close()


def test_every_page_works_from_disk_with_nothing_fetched_from_outside(site, browser):
    pages = sorted(site.glob("*.html"))
    assert {p.name for p in pages} >= {"index.html", "physics.html", "api.html", "posterior.html"}
    math = {}
    for page in pages:
        got = browser.open(page.as_uri())
        assert got["raw"] == [], f"{page.name}: TeX left untypeset: {got['raw'][:3]}"
        broken = [src for src, ok in got["images"] if not ok]
        assert broken == [], f"{page.name}: images that did not load: {broken}"
        math[page.name] = got["math"]
    # the equations are there, typeset: the model page's are most of them
    assert math["physics.html"] >= 100, math
    outside = [u for u in browser.requests() if not u.startswith(("file://", "data:"))]
    assert outside == [], outside


def test_search_answers_from_disk(site, browser):
    browser.open((site / "index.html").as_uri())
    assert browser.evaluate(_SEARCH % json.dumps("Lambert")) > 0
    outside = [u for u in browser.requests() if not u.startswith(("file://", "data:"))]
    assert outside == [], outside
