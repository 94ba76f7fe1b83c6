"""The report as a person sees it: `hev report` rendered by headless
Chromium; every image loads, and the Table 2 numbers on the page are the
ones in the CSVs."""
import csv
import html.parser
import shutil
import subprocess


class Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.attrs_by_id = {}
        self.text_by_id = {}
        self.body = {}
        self.images = []
        self._id = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body":
            self.body = a
        if tag == "img":
            self.images.append(a.get("src"))
        if "id" in a:
            self._id = a["id"]
            self.text_by_id[self._id] = ""

    def handle_data(self, data):
        if self._id:
            self.text_by_id[self._id] += data

    def handle_endtag(self, tag):
        self._id = None


def chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    raise AssertionError("no Chromium: ci/setup installs Debian's chromium package")


def test_report_renders_in_chromium_with_every_image_and_table_2_from_the_csvs(hev, tmp_path):
    out = tmp_path / "report"
    r = subprocess.run([hev, "report", "--out", str(out)], capture_output=True, text=True, check=True)
    assert "Table 2" in r.stdout
    dom = subprocess.run(
        [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
         (out / "report.html").as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout
    page = Page()
    page.feed(dom)
    assert sorted(page.images) == ["engine-drive.png", "hwfet-bsfc.png", "hwfet.png", "recharge.png", "synergy.png",
                                   "udds-bsfc.png", "udds.png"]
    assert page.body.get("data-images-loaded") == "7/7", page.body
    rows = list(csv.DictReader(open(out / "table2.csv")))
    assert [r["run"] for r in rows] == ["engine-drive", "synergy"]
    for row in rows:
        n = row["run"]
        assert page.text_by_id[f"t2-{n}-g_per_kwh"].strip() == row["rig_g_per_kwh"]
        assert page.text_by_id[f"t2-{n}-km_per_l"].strip() == row["rig_km_per_l"]
        assert page.text_by_id[f"t2-{n}-corrected_g_per_kwh"].strip() == row["rig_corrected_g_per_kwh"]
        assert page.text_by_id[f"t2-{n}-corrected_km_per_l"].strip() == row["rig_corrected_km_per_l"]
    # The battery is counted: Synergy draws energy from it, so its corrected
    # fuel per wheel energy is above its raw figure; engine drive's is not.
    by_run = {r["run"]: r for r in rows}
    assert float(by_run["synergy"]["battery_net_kj"]) > 0
    assert float(by_run["synergy"]["rig_corrected_g_per_kwh"]) > float(by_run["synergy"]["rig_g_per_kwh"])
    assert by_run["engine-drive"]["rig_corrected_g_per_kwh"] == by_run["engine-drive"]["rig_g_per_kwh"]
    # The checks table: the page shows the CSV's results; identities are
    # marked as such, and every check that could fail passed.
    checks = list(csv.DictReader(open(out / "checks.csv")))
    for i, c in enumerate(checks):
        assert page.text_by_id[f"check-{i}-result"].strip() == c["result"]
    results = [c["result"] for c in checks]
    assert set(results) <= {"PASS", "identity"}, checks
    assert results.count("PASS") >= 9
    # and the table says what the runs' own CSVs say
    for n in ("engine-drive", "synergy"):
        data = list(csv.DictReader(open(out / f"{n}.csv")))
        fuel_g, dist_m = float(data[-1]["fuel_used_g"]), float(data[-1]["distance_m"])
        km_per_l = (dist_m / 1000) / (fuel_g / 745.0)
        assert abs(km_per_l - float(page.text_by_id[f"t2-{n}-km_per_l"])) < 0.006, n
    assert "3850 rpm" in dom and "lock-up clutch" in dom
    # the drive cycles: the page shows cycles.csv's figures
    cyc = {(r["cycle"], r["powertrain"]): r for r in csv.DictReader(open(out / "cycles.csv"))}
    for c in ("udds", "hwfet"):
        for p in ("hybrid", "conventional"):
            assert f"| {c} | {p} | {float(cyc[(c, p)]['fuel_g']):.1f} g |" in open(out / "report.md").read(), (c, p)
    assert "EPA combined" in dom


def test_report_renders_the_records_it_is_given_without_simulating(hev, tmp_path):
    """`hev report --results DIR` renders what `hev run all` and `hev
    cycles` recorded: a figure changed in the record is the figure on the
    page (a report that ran the simulations again would show its own), and
    a folder without records is refused, naming the file and the command."""
    import json

    res = tmp_path / "results"
    subprocess.run([hev, "run", "all", "--out", str(res)], capture_output=True, check=True)
    subprocess.run([hev, "cycles", "--out", str(res / "cycles")], capture_output=True, check=True)
    record = json.loads((res / "runs.json").read_text())
    syn = next(r for r in record["runs"] if r["name"] == "synergy")
    syn["summary"]["mileage_km_per_l"] = 12.34
    (res / "runs.json").write_text(json.dumps(record))
    out = tmp_path / "report"
    r = subprocess.run([hev, "report", "--results", str(res), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = {row["run"]: row for row in csv.DictReader(open(out / "table2.csv"))}
    assert rows["synergy"]["rig_km_per_l"] == "12.34"
    assert "| synergy | 313.504 |" in (out / "report.md").read_text()
    # the CSVs the page links are in the report's folder
    assert (out / "synergy.csv").read_bytes() == (res / "synergy.csv").read_bytes()
    # without its cycles' record: refused, naming it and what writes it
    (res / "cycles" / "cycles.json").unlink()
    r = subprocess.run([hev, "report", "--results", str(res), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode != 0 and "cycles.json" in r.stderr, r.stderr
    # cycles recorded without their time series: refused, saying which to write
    subprocess.run([hev, "cycles", "--series", "none", "--out", str(res / "cycles")], capture_output=True, check=True)
    r = subprocess.run([hev, "report", "--results", str(res), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode != 0 and "--series none" in r.stderr and "--series csv" in r.stderr, r.stderr
    # a vehicle of its own does not apply to recorded runs
    r = subprocess.run([hev, "report", "--results", str(res), "--set", "psd.ring_to_sun_ratio=2.5"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--results renders the records" in r.stderr, r.stderr
