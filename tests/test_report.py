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
