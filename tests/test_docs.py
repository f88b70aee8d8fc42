"""The documentation as a reader meets it: every example runs, the site builds strict, and no
link of the built site is broken.

Examples. Every fenced block of README.md and docs/ of these kinds is executed, page by
page in the page's order, in a fresh folder holding a copy of ``examples/`` (on the path, as
``PYTHONPATH=examples`` puts it):

* ``python``: run with ``exec`` in one namespace per page. A block whose first line is
  ``# examples/NAME.py`` is that file's listing: it must equal the shipped file, and is
  written into the folder (for the commands that import it) instead of being run.
* ``pycon``: run by doctest in the same namespace: the outputs shown are checked.
* ``toml`` whose first line is ``# NAME.toml``: written to that file before the page's
  commands run (the scenario and spec files the pages show).
* ``console``: each ``$ `` line is a command (``VAR=value`` prefixes set the environment):
  ``auvtrack ...`` runs in process through ``auvtrack.cli.main`` and must exit 0,
  ``python FILE ...`` runs in a subprocess.

A block preceded by the line ``<!-- test: slow -->`` runs in the slow profile only (``-m
slow`` runs every block of the page, in order); ``text`` blocks (synopses, outputs,
``make`` targets) are not run. The site is built with ``mkdocs build --strict`` into a
temporary folder; the links and images of every built page are checked, and the search is
tried in headless Chromium from ``file://``.
"""
from __future__ import annotations

import base64
import dataclasses
import doctest
import html.parser
import importlib.util
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import urllib.parse
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(p for p in DOCS.rglob("*.md") if "_hooks" not in p.parts)]
FENCE = re.compile(r"^(?P<indent> *)```(?P<lang>[\w-]*)[^\n]*\n(?P<body>.*?)^(?P=indent)```[ \t]*$",
                   re.M | re.S)
SLOW_MARK = "<!-- test: slow -->"
RUN = ("python", "pycon", "toml", "console")


@dataclasses.dataclass(frozen=True)
class Block:
    page: Path
    line: int
    lang: str
    text: str
    slow: bool

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1].strip()
        body = "\n".join(line[len(m["indent"]):] for line in m["body"].splitlines())
        out.append(Block(page, text.count("\n", 0, m.start()) + 1, m["lang"], body,
                         before == SLOW_MARK))
    return out


def page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def runnable(page: Path) -> list[Block]:
    return [b for b in blocks(page) if b.lang in RUN]


QUICK = [p for p in PAGES if any(not b.slow for b in runnable(p) if b.lang != "toml")]
SLOW = [p for p in PAGES if any(b.slow for b in runnable(p))]


# --- running a page's examples -------------------------------------------------------------

def _listing(block: Block) -> str | None:
    first = block.text.splitlines()[0] if block.text else ""
    m = re.fullmatch(r"# ((?:examples/)?[\w./-]+\.(?:py|toml))", first.strip())
    return m.group(1) if m else None


def _command_lines(text: str) -> list[str]:
    lines, current = [], None
    for raw in text.splitlines():
        if current is not None:
            current += " " + raw.strip()
        elif raw.startswith("$ "):
            current = raw[2:].strip()
        else:
            continue
        if current.endswith("\\"):
            current = current[:-1]
        else:
            lines.append(current)
            current = None
    return lines


def _run_command(line: str, where: str, folder: Path, monkeypatch) -> None:
    from auvtrack.cli import main

    argv = shlex.split(line, comments=True)
    env = {}
    while argv and re.fullmatch(r"[A-Z_][A-Z0-9_]*=.*", argv[0]):
        key, _, value = argv.pop(0).partition("=")
        env[key] = value
    assert argv, f"{where}: an empty command"
    if argv[0] == "auvtrack":
        with monkeypatch.context() as m:
            for key, value in env.items():
                if key == "PYTHONPATH":  # in process: onto sys.path (examples/: the shipped
                    for p in reversed(value.split(os.pathsep)):  # one, as the listings equal it)
                        m.syspath_prepend(str(ROOT / p if p == "examples" else folder / p))
                else:
                    m.setenv(key, value)
            code = main(argv[1:])
        assert code == 0, f"{where}: `{line}` exited with {code}"
    elif argv[0] == "python":
        full = {**os.environ, **env, "MPLBACKEND": "Agg"}
        full["PYTHONPATH"] = os.pathsep.join(
            [str(folder / p) for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
            + [str(ROOT / "src")])
        done = subprocess.run([sys.executable, *argv[1:]], cwd=folder, env=full,
                              capture_output=True, text=True, timeout=1800)
        assert done.returncode == 0, f"{where}: `{line}` failed:\n{done.stderr[-3000:]}"
    else:
        raise AssertionError(f"{where}: `{argv[0]}` is no command the docs' tests can run "
                             "(auvtrack or python); show it in a ```text block")


def run_page(page: Path, folder: Path, monkeypatch, include_slow: bool) -> int:
    """Run the page's blocks in order (the slow ones too if ``include_slow``); the count."""
    shutil.copytree(ROOT / "examples", folder / "examples")
    monkeypatch.chdir(folder)
    # the shipped examples/ on the path (the listings are checked equal to it): its compiled
    # laws' disk cache is the one the other tests fill
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace = {"__name__": f"docs_{page.stem.replace('-', '_')}"}
    ran = 0
    for block in runnable(page):
        if block.slow and not include_slow:
            continue
        listing = _listing(block)
        if block.lang == "toml" or (block.lang == "python" and listing):
            if listing is None:
                continue  # a fragment of a file, shown for its keys
            shipped = ROOT / listing
            if listing.startswith("examples/"):
                body = block.text.split("\n", 1)[1]  # without the line naming the file
                assert shipped.read_text(encoding="utf-8").rstrip() == body.rstrip(), \
                    f"{block.where}: the listing differs from the shipped {listing}"
            target = folder / listing
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(block.text + "\n", encoding="utf-8")
            continue
        ran += 1
        if block.lang == "python":
            code = compile(block.text, block.where, "exec")
            exec(code, namespace)  # noqa: S102 (the docs' own example)
        elif block.lang == "pycon":
            test = doctest.DocTestParser().get_doctest(block.text, namespace, block.where,
                                                       block.where, 0)
            runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS
                                           | doctest.NORMALIZE_WHITESPACE)
            out = []
            runner.run(test, out=out.append, clear_globs=False)
            namespace.update(test.globs)  # a DocTest runs in a copy of the namespace
            assert runner.failures == 0, f"{block.where}:\n" + "".join(out)
        else:
            for line in _command_lines(block.text):
                _run_command(line, block.where, folder, monkeypatch)
    import matplotlib.pyplot as plt

    plt.close("all")
    return ran


@pytest.mark.parametrize("page", QUICK, ids=page_id)
def test_examples_run(page, tmp_path, monkeypatch):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the seed's gains warn (SPR); the examples say so
        assert run_page(page, tmp_path, monkeypatch, include_slow=False) > 0


@pytest.mark.slow
@pytest.mark.parametrize("page", SLOW, ids=page_id)
def test_every_example_runs(page, tmp_path, monkeypatch):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert run_page(page, tmp_path, monkeypatch, include_slow=True) > 0


def test_every_page_has_its_examples_found():
    """The fences are read as intended: no block of an unknown kind, no unclosed fence."""
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        found = blocks(page)
        fences = [ln for ln in text.splitlines() if ln.lstrip().startswith("```")]
        assert len(fences) == 2 * len(found), f"{page_id(page)}: an unmatched fence"
        for b in found:
            assert b.lang in (*RUN, "text"), f"{b.where}: a ```{b.lang} block (use python, " \
                "pycon, toml, console or text)"
            if b.lang == "console":
                assert _command_lines(b.text), f"{b.where}: a console block without `$ ` lines"


def test_readme_fits_on_two_screens():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150
    assert lines.index("make demo     # sets up .venv (auvtrack and CasADi), then reproduces "
                       "the seed into ./reproduction") < 25


def test_docs_speak_of_the_seed_and_auvtrack():
    """No commit hashes, and no word of how the work was organised."""
    for page in PAGES:
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            where = f"{page_id(page)}:{n}: {line.strip()}"
            assert not re.search(r"\bissues?\b|\btask item|\bsession\b", line,
                                 re.I), where
            assert not re.search(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b", line), \
                where


# --- the site ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site, built strict (a warning fails the build)."""
    out = tmp_path_factory.mktemp("site") / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-5000:]}"
    return out


class _Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.links: list[tuple[str, str]] = []  # (tag.attribute, value)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for key in ("id", "name") if tag == "a" else ("id",):
            if attrs.get(key):
                self.ids.add(attrs[key])
        for key in ("href", "src"):
            if attrs.get(key) and not (tag == "link" and attrs.get("rel") in ("preconnect",)):
                self.links.append((f"{tag}.{key}", attrs[key]))


def parse(path: Path) -> _Page:
    p = _Page()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_site_has_every_page_and_no_broken_link(site):
    pages = {p: parse(p) for p in site.rglob("*.html")}
    for md in (p for p in PAGES if p.parent != ROOT):
        built = site / md.relative_to(DOCS).with_suffix(".html")
        assert built in pages, f"{md} was not built"
    for package in ("engine", "model", "control", "config", "cli", "schema"):
        assert site / "reference" / "api" / f"{package}.html" in pages
    broken = []
    for path, page in pages.items():
        if path == site / "404.html":  # served by a web server at any depth: absolute links
            continue
        for kind, link in page.links:
            url = urllib.parse.urlsplit(link)
            if url.scheme or link.startswith("//"):
                if url.scheme not in ("http", "https", "mailto", "data", "javascript"):
                    broken.append(f"{path.relative_to(site)}: {kind} {link}")
                continue
            target = (path.parent / urllib.parse.unquote(url.path)).resolve() if url.path \
                else path
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{path.relative_to(site)}: {kind} {link} (no such file)")
            elif url.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else parse(target).ids
                if urllib.parse.unquote(url.fragment) not in ids:
                    broken.append(f"{path.relative_to(site)}: {kind} {link} (no such anchor)")
    assert not broken, "\n".join(broken[:40])


def test_site_images_decode(site):
    from PIL import Image

    images = [p for p in site.rglob("*") if p.suffix.lower() in (".png", ".jpg", ".jpeg")]
    assert any(p.name == "seed-ct-run.png" for p in images)
    for p in images:
        with Image.open(p) as im:
            im.load()
            assert im.width > 0 and im.height > 0, p


def test_generated_reference_pages(site):
    """The CLI page lists every command and option of the parser; the schema page every key
    of every scenario table; the API page a function's signature from its docstring."""
    from auvtrack.cli import COMMANDS, make_parser
    from auvtrack.config.scenarios import TABLES
    from auvtrack.schema import key_of

    cli = (site / "reference" / "cli.html").read_text(encoding="utf-8")
    sub = next(a for a in make_parser()._actions if hasattr(a, "choices") and a.choices)
    for name in COMMANDS:
        assert f'id="auvtrack-{name}"' in cli
        for action in sub.choices[name]._actions:
            for flag in action.option_strings if action.dest != "help" else ():
                assert f"<code>{flag}</code>" in cli, (name, flag)
    schema = (site / "reference" / "schema.html").read_text(encoding="utf-8")
    for table, cls in TABLES.items():
        assert f'id="{table}"' in schema
        for f in dataclasses.fields(cls):
            assert f"<code>{key_of(f)}</code>" in schema, (table, f.name)
    api = (site / "reference" / "api" / "engine.html").read_text(encoding="utf-8")
    assert 'id="auvtrack.engine.simulate.simulate"' in api


SEARCH = """new Promise(resolve => {
  const input = document.querySelector('input.md-search__input');
  input.focus();
  input.value = 'turning circle';
  input.dispatchEvent(new Event('focus'));
  input.dispatchEvent(new KeyboardEvent('keyup', {key: 'e', bubbles: true}));
  input.dispatchEvent(new Event('input', {bubbles: true}));
  let tries = 0;
  const poll = () => {
    const items = document.querySelectorAll('.md-search-result__item');
    if (items.length || ++tries > 150) resolve(items.length);
    else setTimeout(poll, 100);
  };
  poll();
})"""
IMAGES = """Promise.all(Array.from(document.images).map(
  img => img.decode().then(() => [img.currentSrc, img.naturalWidth], () => [img.currentSrc, 0])))"""


def browse(site: Path, pages: list[str], search: bool = False) -> dict:
    """Load each page from file:// in headless Chromium: what it requested, its errors, its
    images' decoded widths and a screenshot (beside the site); then, if asked, search."""
    from test_browser import CHROMIUM, DevTools

    if CHROMIUM is None:
        pytest.skip("Chromium is not installed (.ci/run installs the Debian package 'chromium')")
    seen = {}
    with tempfile.TemporaryDirectory() as profile:
        cdp = DevTools(profile)
        try:
            session = cdp.page(width=1280, height=900)
            for name in pages:
                cdp.events.clear()
                cdp.call("Page.navigate", session, url=(site / name).as_uri())
                cdp.wait_for("Page.loadEventFired")
                images = cdp.call("Runtime.evaluate", session, expression=IMAGES,
                                  awaitPromise=True, returnByValue=True)["result"]["value"]
                shot = cdp.call("Page.captureScreenshot", session, format="png")["data"]
                (site.parent / (name.replace("/", "_") + ".png")).write_bytes(
                    base64.b64decode(shot))
                found = None
                if search:
                    found = cdp.call("Runtime.evaluate", session, expression=SEARCH,
                                     awaitPromise=True, returnByValue=True,
                                     timeout=60.0)["result"]["value"]
                events = list(cdp.events)
                seen[name] = {
                    "requests": [e["params"]["request"]["url"] for e in events
                                 if e.get("method") == "Network.requestWillBeSent"],
                    "errors": [e for e in events if e.get("method") == "Runtime.exceptionThrown"
                               or (e.get("method") == "Log.entryAdded"
                                   and e["params"]["entry"]["level"] == "error")
                               or (e.get("method") == "Runtime.consoleAPICalled"
                                   and e["params"]["type"] in ("error", "assert"))],
                    "images": images, "found": found}
        finally:
            cdp.close()
    for name, page in seen.items():
        assert page["requests"] and all(u.startswith(("file://", "data:", "blob:"))
                                        for u in page["requests"]), (name, page["requests"])
        assert not page["errors"], (name, page["errors"])
        assert all(width > 0 for _, width in page["images"]), (name, page["images"])
    return seen


def test_site_in_chromium_from_file_with_search(site):
    """The landing page (its figure decoded), an API page and the schema page load from disk
    with no request leaving the site and no error; the search finds a phrase."""
    seen = browse(site, ["index.html", "reference/api/engine.html", "reference/schema.html"],
                  search=True)
    assert any(src.endswith("seed-ct-run.png") and w > 800 for src, w in seen["index.html"]["images"])
    assert all(page["found"] > 0 for page in seen.values()), \
        "the search found nothing for 'turning circle' opened from file://"


@pytest.mark.slow
def test_every_page_loads_in_chromium(site):
    browse(site, sorted(str(p.relative_to(site)) for p in site.rglob("*.html")
                        if p.name != "404.html"))


# --- numbers the docs quote, recomputed ----------------------------------------------------

def test_linear_turn_is_the_steady_state_of_eqs_21_22():
    """0 = a [v, r]ᵀ u + b [δs, 0]ᵀ u², solved by Cramer's rule; the radii from it (the
    rudder-unit page prints these numbers from ``linear_turn``)."""
    from auvtrack.maneuvers import linear_turn, steady_state_linear
    from auvtrack.model.vehicle import load_vehicle

    for name in ("seed", "seed-physical"):
        t = linear_turn(load_vehicle(name))
        m = load_vehicle(name).coefficients.model_matrices()
        a, b = m["a"], m["b"]
        f1, f2 = -b[0, 0] * 10.0, -b[1, 0] * 10.0
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        v, r = (f1 * a[1, 1] - a[0, 1] * f2) / det, (a[0, 0] * f2 - a[1, 0] * f1) / det
        assert (t["v_U"], t["r_rad_per_T"]) == pytest.approx((v, r), rel=1e-12)
        assert t["yaw_radius_L"] == pytest.approx(1 / abs(r), rel=1e-12)
        assert t["path_radius_L"] == pytest.approx(math.hypot(1, v) / abs(r), rel=1e-12)
        assert (v, r) == pytest.approx(steady_state_linear(load_vehicle(name), 10.0, 0.0))


def test_report_states_the_turns_the_docs_compute():
    from auvtrack.maneuvers import linear_turn
    from auvtrack.model.vehicle import load_vehicle
    from auvtrack.reproduce import model_report
    from auvtrack.reproduce.report import Paragraph

    section = model_report.section()
    text = next(b.text for b in section.blocks
                if isinstance(b, Paragraph) and "per degree" in b.text)
    deg, rad = (linear_turn(load_vehicle(n)) for n in ("seed", "seed-physical"))
    assert f"radius of about {deg['yaw_radius_L']:.2f} L" in text
    assert f"r ≈ {abs(deg['r_rad_per_T']):.0f} rad/T, sway {deg['v_U']:.1f} U" in text
    assert f"turns on about {rad['yaw_radius_L']:.1f} L" in text


def test_current_table_is_what_the_script_computes():
    """The currents page's table is the output of examples/current_effects.py, and its
    ground-track cell is the closed form of the offset a wrong sway velocity leaves."""
    from auvtrack.control.laws import SPRWarning
    from auvtrack.model.vehicle import load_vehicle

    spec = importlib.util.spec_from_file_location("current_effects",
                                                  ROOT / "examples" / "current_effects.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        table = mod.table()
    page = (DOCS / "explanation" / "currents.md").read_text(encoding="utf-8")
    assert table in page
    row = next(line for line in table.splitlines()
               if line.startswith("| computed torque, `seed-physical`"))
    e_y, e_psi = (float(x) for x in re.findall(r"([\d.]+) ?(?:L|°)", row.split("|")[4])[:2])
    a = load_vehicle("seed-physical").coefficients.model_matrices()["a"]
    lam, v_c = 2.0, 0.02  # ground-track v is off by v_c: offsets a11 u v_c/λ², a21 u v_c/λ²
    assert e_y == pytest.approx(abs(a[0, 0]) * v_c / lam ** 2, rel=0.02)
    assert e_psi == pytest.approx(math.degrees(abs(a[1, 0]) * v_c / lam ** 2), rel=0.02)
    assert row.split("|")[3].startswith(" < 1e-9 L, < 1e-9°")  # water-track v: cancelled
