"""Compression test files as labs export them (orchestrator.identification.lab_files).

Every file is written here from one known curve (the numbers are computed in the test, independent
of the model): a silicone-like cylinder, diameter 50 mm, height 30 mm, compressed to 67 % nominal
strain with s(e) = 80 kPa e + 400 kPa e^3. Each test asserts the nominal strain and stress (SI) read
back against that curve.
"""

import math

import numpy as np
import openpyxl
import pytest
import yaml

from orchestrator.errors import InputError
from orchestrator.identification.lab_files import (ColumnMap, ColumnSpec, classify_column, column_map_from_options, load_column_map,
                                    read_geometry, read_test, read_tests, unit_from_name)

D, H = 0.050, 0.030                       # m
AREA = math.pi * D ** 2 / 4               # m2
STRAIN = np.linspace(0.0, 0.67, 24)       # nominal, compression positive
STRESS = 80e3 * STRAIN + 400e3 * STRAIN ** 3   # nominal, Pa
LATERAL = 0.3 * STRAIN                    # lateral expansion (a made-up apparent Poisson ratio of 0.3)
TIME = np.arange(len(STRAIN)) * 2.0       # s

INSTRON_METADATA = [                      # 7 lines before the header, as an Instron export writes them
    "EF10_0T_A_sample_1",                 # the issue's file: pandas' sniffer split this line on "_"
    "Sample: A",
    "Cylinder Diameter: 50mm",
    "Height, 30 mm",
    "Test speed: 10 mm/min",
    'Operator,"J. Doe"',
    "Date: 2024-03-01",
]


def _fmt(value: float, decimal: str = ".") -> str:
    text = f"{value:.10g}"
    return text.replace(".", ",") if decimal == "," else text


def _write_csv(path, metadata, header, columns, sep=",", decimal=".", encoding="utf-8"):
    lines = list(metadata) + [sep.join(header)]
    lines += [sep.join(_fmt(v, decimal) for v in row) for row in zip(*columns)]
    path.write_bytes(("\n".join(lines) + "\n").encode(encoding))
    return path


def _assert_curve(test, strain=STRAIN, stress=STRESS, rtol=1e-7):
    np.testing.assert_allclose(test.strain, strain, rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(test.stress, stress, rtol=rtol, atol=1e-6)


# ----------------------------------------------------------------------------- lab files as they come


def test_instron_export_with_seven_metadata_lines(tmp_path):
    """The issue's file: 7 metadata lines, then Time (s), Compression (mm) positive, Load (N)."""
    path = _write_csv(tmp_path / "instron.csv", INSTRON_METADATA, ["Time (s)", "Compression (mm)", "Load (N)"],
                      [TIME, STRAIN * H * 1e3, STRESS * AREA])
    # the command line, and with nothing but the file
    cmap = column_map_from_options(None, columns={"displacement": "Compression (mm):mm", "force": "Load (N):N"},
                                   shape="cylinder", diameter_mm=50, height_mm=30)
    for test in (read_test(path, cmap), read_test(path)):
        _assert_curve(test)
        assert test.specimen.shape == "cylinder"
        assert test.specimen.width == pytest.approx(D) and test.specimen.height == pytest.approx(H)
        assert test.header_line == 8 and test.lines[0] == 9 and test.lines[-1] == 8 + len(STRAIN)
        np.testing.assert_allclose(test.time, TIME)
        assert test.input_kind == "displacement/force"
        assert not any("sign flipped" in n for n in test.notes)
    assert any(n.startswith("header at line 8 after 7 lines of metadata") for n in test.notes)
    assert any("geometry from the file's metadata" in n and "diameter 50 mm (line 3)" in n and "height 30 mm (line 4)" in n
               for n in test.notes)
    assert test.metadata["Sample"] == "A" and test.metadata["Operator"] == "J. Doe"
    assert test.columns["force"] == ColumnSpec("Load (N)", "N")


def test_metadata_kpa_stress_and_positive_compression_read_from_column_names_only(tmp_path):
    """A file with metadata lines, a kPa stress column and positive compression is read with nothing
    but the column names."""
    path = _write_csv(tmp_path / "kpa.csv", ["# silicone cylinder", "Specimen diameter = 5 cm", "Height: 30 mm",
                                             "Shape: cylinder", ""],
                      ["Time (s)", "Compression (mm)", "Stress (kPa)"], [TIME, STRAIN * H * 1e3, STRESS / 1e3])
    test = read_test(path)                         # no column map, no units, no geometry options
    _assert_curve(test)
    assert test.specimen.describe() == "cylinder, diameter 50 mm, height 30 mm"
    assert {q: (s.column, s.unit) for q, s in test.columns.items()} == {
        "displacement": ("Compression (mm)", "mm"), "stress": ("Stress (kPa)", "kPa"), "time": ("Time (s)", "s")}
    # the way the CLI will call it with no column options
    cmap = column_map_from_options(None, columns={q: None for q in ("displacement", "strain", "force", "stress", "lateral", "time")})
    _assert_curve(read_tests([path], cmap)[0])


def test_kpa_stress_and_percent_strain(tmp_path):
    header = ["Strain %", "Stress [kPa]", "Lateral strain [%]"]
    path = _write_csv(tmp_path / "percent.csv", ["Shape: cube", "Side: 40 mm", "Height: 40 mm"], header,
                      [STRAIN * 100, STRESS / 1e3, LATERAL * 100], sep="\t")
    test = read_test(path)
    _assert_curve(test)
    np.testing.assert_allclose(test.lateral, LATERAL, rtol=1e-7, atol=1e-12)
    assert test.specimen.describe() == "cube, side 40 mm, height 40 mm" and test.input_kind == "strain/stress"
    # a strain column without any unit whose values exceed 1 is in %
    path = _write_csv(tmp_path / "bare.csv", [], ["Strain", "Stress (kPa)"], [STRAIN * 100, STRESS / 1e3])
    test = read_test(path, ColumnMap(shape="cube", width=0.04, height=0.04))
    _assert_curve(test)
    assert any("impossible as a strain fraction" in n for n in test.notes)


def test_german_export_semicolons_decimal_commas_cp1252(tmp_path):
    metadata = ["Prüfprotokoll Druckversuch;;", "Probe;Z1;", "Durchmesser;50,0;mm", "Höhe;30,0;mm", "Form;Zylinder;", ";;"]
    header = ["Prüfzeit in s", "Standardweg in mm", "Standardkraft in kN", "Dehnung in %"]
    path = _write_csv(tmp_path / "zwick.csv", metadata, header,
                      [TIME, STRAIN * H * 1e3, STRESS * AREA / 1e3, STRAIN * 100], sep=";", decimal=",", encoding="cp1252")
    test = read_test(path)
    _assert_curve(test)
    assert test.specimen.describe() == "cylinder, diameter 50 mm, height 30 mm"
    assert test.columns["displacement"].column == "Standardweg in mm" and test.columns["force"].unit == "kN"
    assert test.header_line == 7 and test.lines[0] == 8
    # raw measurements are preferred to the derived strain, and the note says how to choose
    assert any("'Dehnung in %'" in n and "--strain" in n for n in test.notes)
    test = read_test(path, column_map_from_options(None, columns={"strain": "Dehnung in %"}))
    _assert_curve(test)
    assert test.input_kind == "strain/stress"


def test_excel_with_a_title_block(tmp_path):
    wb = openpyxl.Workbook()
    ws = wb.active
    ws["A1"] = "Compression test report"
    ws.merge_cells("A1:D1")
    rows = [("Specimen", "S-1"), ("Shape", "cube"), ("Side (mm)", 40), ("Height:", 40, "mm")]
    for r, row in enumerate(rows, start=3):
        for c, value in enumerate(row, start=1):
            ws.cell(r, c, value)
    ws.append([])
    ws.append(["Time [s]", "Deformation [mm]", "Force [kN]", "Lateral strain [%]"])
    side = 0.040
    for t, e, s, lat in zip(TIME, STRAIN, STRESS, LATERAL):
        ws.append([t, -e * side * 1e3, -s * side ** 2 / 1e3, lat * 100])     # compression negative
    ws.append([])
    wb.save(tmp_path / "report.xlsx")
    test = read_test(tmp_path / "report.xlsx")
    _assert_curve(test)
    np.testing.assert_allclose(test.lateral, LATERAL, rtol=1e-7, atol=1e-12)
    assert test.specimen.describe() == "cube, side 40 mm, height 40 mm"
    assert test.header_line == 8 and test.lines[0] == 9            # spreadsheet rows
    assert sum("sign flipped" in n for n in test.notes) == 2


def test_bluehill_units_row_and_negative_compression(tmp_path):
    metadata = ['"Results Table 1"', '"Specimen label","A"', '"Diameter","50.000","mm"', '"Height","30.000","mm"', ""]
    lines = metadata + ['"Time","Extension","Load"', '"(s)","(mm)","(N)"']
    lines += [f'"{t:.6f}","{-e * H * 1e3:.10g}","{-s * AREA:.10g}"' for t, e, s in zip(TIME, STRAIN, STRESS)]
    path = tmp_path / "bluehill.csv"
    path.write_text("\n".join(lines) + "\n")
    test = read_test(path)
    _assert_curve(test)
    assert test.specimen.describe() == "cylinder, diameter 50 mm, height 30 mm"
    assert test.header_line == 6 and test.lines[0] == 8
    assert {q: s.unit for q, s in test.columns.items()} == {"displacement": "mm", "force": "N", "time": "s"}
    assert sum("sign flipped" in n for n in test.notes) == 2
    # the user may name the column with or without the unit of the units row
    cmap = column_map_from_options(None, columns={"force": "Load (N)", "displacement": "Extension"})
    _assert_curve(read_test(path, cmap))


def test_negative_strain_and_stress_tension_convention(tmp_path):
    geometry = ["Diameter: 50 mm", "Height: 30 mm"]
    path = _write_csv(tmp_path / "neg.csv", geometry, ["Strain (%)", "Stress (MPa)"], [-STRAIN * 100, -STRESS / 1e6])
    _assert_curve(read_test(path))
    # true strain in the tension convention: eps_t = ln(1 + eps_e), eps_e = -e < 0
    true_strain = np.log1p(-STRAIN)
    true_stress = -STRESS * (1 - STRAIN)
    path = _write_csv(tmp_path / "neg_true.csv", geometry, ["True strain (-)", "True stress (MPa)"],
                      [true_strain, true_stress / 1e6])
    _assert_curve(read_test(path))


def test_true_stress_and_true_strain(tmp_path):
    geometry = ["Cylinder Diameter: 50mm", "Height: 30mm"]
    true_strain = -np.log(1 - STRAIN)                     # compression positive
    # incompressible: s_true = s_nominal (1 - e)
    path = _write_csv(tmp_path / "true.csv", geometry, ["Time (s)", "True strain (mm/mm)", "True stress (MPa)"],
                      [TIME, true_strain, STRESS * (1 - STRAIN) / 1e6])
    test = read_test(path)
    _assert_curve(test)
    assert test.columns["strain"].kind == "true" and test.columns["stress"].kind == "true"
    assert any("constant volume" in n and "approximation" in n for n in test.notes)
    # with the specimen's lateral data the real area is used: s_true = s_nominal / (1 + lateral)^2
    path = _write_csv(tmp_path / "true_lat.csv", geometry,
                      ["True strain (mm/mm)", "True stress (MPa)", "Diameter change (mm)"],
                      [true_strain, STRESS / (1 + LATERAL) ** 2 / 1e6, LATERAL * D * 1e3])
    test = read_test(path)
    _assert_curve(test)
    np.testing.assert_allclose(test.lateral, LATERAL, rtol=1e-7, atol=1e-12)
    assert any("measured lateral strain" in n for n in test.notes)
    # kind overrides the names: an unlabelled true stress, and a "True" column that is not
    path = _write_csv(tmp_path / "plain.csv", geometry, ["Strain (%)", "Stress (MPa)"],
                      [STRAIN * 100, STRESS * (1 - STRAIN) / 1e6])
    _assert_curve(read_test(path, column_map_from_options(None, kind="stress=true")))
    _assert_curve(read_test(path, column_map_from_options(None, kind="engineering")), stress=STRESS * (1 - STRAIN))
    named = _write_csv(tmp_path / "named_true.csv", geometry, ["True strain", "True stress (MPa)"],
                       [true_strain, STRESS / 1e6])      # no unit: a true strain up to 1.1 is still a fraction
    _assert_curve(read_test(named, column_map_from_options(None, kind="stress=engineering")))
    (tmp_path / "map.yaml").write_text(yaml.safe_dump({"columns": {"stress": {"column": "Stress (MPa)", "kind": "true"}}}))
    _assert_curve(read_test(path, load_column_map(tmp_path / "map.yaml")))
    with pytest.raises(InputError, match=r"kind true given, but the columns read are 'Compression \(mm\)'"):
        read_test(_write_csv(tmp_path / "df.csv", geometry, ["Compression (mm)", "Load (N)"], [STRAIN * H * 1e3, STRESS * AREA]),
                  column_map_from_options(None, kind="true"))


def test_column_aligned_text_export(tmp_path):
    lines = ["EF10_0T_A_sample_1", "Cylinder Diameter: 50 mm", "Height: 30 mm", "",
             "Time (s)     Compression (mm)     Load (N)"]
    lines += [f"{t:8.2f}     {e * H * 1e3:.10g}     {s * AREA:.10g}" for t, e, s in zip(TIME, STRAIN, STRESS)]
    (tmp_path / "aligned.txt").write_text("\n".join(lines) + "\n")
    test = read_test(tmp_path / "aligned.txt")
    _assert_curve(test)
    assert test.specimen.describe() == "cylinder, diameter 50 mm, height 30 mm" and test.header_line == 5


def test_options_and_yaml_skip_rows_kind_and_geometry_precedence(tmp_path):
    path = _write_csv(tmp_path / "instron.csv", INSTRON_METADATA, ["Time (s)", "Compression (mm)", "Load (N)"],
                      [TIME, STRAIN * H * 1e3, STRESS * AREA])
    _assert_curve(read_test(path, column_map_from_options(None, skip_rows=7)))
    (tmp_path / "map.yaml").write_text(yaml.safe_dump({
        "skip_rows": 7, "kind": "engineering", "columns": {"force": {"column": "Load (N)"}},
        "files": {"instron.csv": {"height_mm": 29.5}}}))
    cmap = load_column_map(tmp_path / "map.yaml")
    assert cmap.skip_rows == 7 and cmap.kind == {"strain": "engineering", "stress": "engineering"}
    test = read_test(path, cmap)
    assert test.specimen.height == pytest.approx(0.0295)           # files: entry > the file's metadata
    np.testing.assert_allclose(test.strain, STRAIN * H / 0.0295, rtol=1e-7)
    assert any("the file gives a height of 30 mm (line 4); 29.5 mm used" in n for n in test.notes)
    # an explicit unit wins over the name's, with a note
    test = read_test(path, column_map_from_options(None, columns={"force": "Load (N):kN"}))
    _assert_curve(test, stress=STRESS * 1e3)
    assert any("unit kN given for 'Load (N)' overrides the N of its name" in n for n in test.notes)


# ----------------------------------------------------------------------------- errors: one line, file, column, line


def test_header_not_found_and_skip_rows_fallback(tmp_path):
    path = tmp_path / "noheader.csv"
    path.write_text("Sample: A\nDiameter: 50 mm\nHeight: 30 mm\n0,0\n1.5,20\n3.0,45\n")
    with pytest.raises(InputError, match=r"cannot find the header row: numbers start at line 4 .*--skip-rows N") as err:
        read_test(path)
    assert err.value.source == str(path) and "\n" not in str(err.value)
    # a header that names a column by a number is not guessed; --skip-rows says where it is
    path = _write_csv(tmp_path / "numbered.csv", ["Diameter: 50 mm", "Height: 30 mm"], ["Compression (mm)", "Load (N)", "1000"],
                      [STRAIN * H * 1e3, STRESS * AREA, STRAIN])
    with pytest.raises(InputError, match="cannot find the header row"):
        read_test(path)
    _assert_curve(read_test(path, column_map_from_options(None, skip_rows=2)))


def test_no_numeric_rows(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("Sample: A\nTime (s),Compression (mm),Load (N)\nstart,zero,none\n")
    with pytest.raises(InputError, match=r"text.csv: no numeric data rows: no line has numbers in two or more columns"):
        read_test(path)
    path = _write_csv(tmp_path / "header_only.csv", INSTRON_METADATA, ["Compression (mm)", "Load (N)"], [[], []])
    with pytest.raises(InputError, match="no numeric data rows"):
        read_test(path)


def test_ambiguous_load_columns_name_both_and_the_option(tmp_path):
    path = _write_csv(tmp_path / "two.csv", INSTRON_METADATA, ["Compression (mm)", "Load (N)", "Force (kN)"],
                      [STRAIN * H * 1e3, STRESS * AREA, STRESS * AREA / 1e3])
    with pytest.raises(InputError) as err:
        read_test(path)
    message = str(err.value)
    assert message.startswith(str(path) + ": ") and "\n" not in message
    assert "2 candidate force columns in the header (line 8): 'Load (N)', 'Force (kN)'" in message
    assert "choose one with --force 'COLUMN[:UNIT]' (columns.force in a column map)" in message
    _assert_curve(read_test(path, column_map_from_options(None, columns={"force": "Force (kN)"})))


def test_bad_value_and_missing_column_name_column_and_line(tmp_path):
    path = _write_csv(tmp_path / "bad.csv", INSTRON_METADATA, ["Compression (mm)", "Load (N)"],
                      [STRAIN * H * 1e3, STRESS * AREA])
    lines = path.read_text().splitlines()
    lines[11] = lines[11].split(",")[0] + ",n/a"          # file line 12
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"bad.csv: Load \(N\): non-numeric value 'n/a' at line 12 \(1 bad value"):
        read_test(path)
    with pytest.raises(InputError, match=r"bad.csv: Kraft: no such column in the header \(line 8\); the file has "
                                         r"'Compression \(mm\)', 'Load \(N\)'"):
        read_test(path, column_map_from_options(None, columns={"force": "Kraft:N"}))
    good = _write_csv(tmp_path / "good.csv", INSTRON_METADATA, ["Compression (mm)", "Load (N)"],
                      [STRAIN * H * 1e3, STRESS * AREA])
    with pytest.raises(InputError, match=r"good.csv: Load \(N\): the unit 'N' in the column name is not a pressure; "
                                         r"give the unit: --stress 'Load \(N\):UNIT'"):
        read_test(good, column_map_from_options(None, columns={"stress": "Load (N)"}))
    with pytest.raises(InputError, match=r"good.csv: Compression \(mm\): a nominal strain of 67000 % at line 32: "
                                         r"100 % or more is impossible"):
        read_test(good, column_map_from_options(None, columns={"displacement": "Compression (mm):m"}))


def test_missing_geometry_says_the_file_does_not_give_it(tmp_path):
    path = _write_csv(tmp_path / "nogeom.csv", ["Sample: A"], ["Compression (mm)", "Load (N)"], [STRAIN * H * 1e3, STRESS * AREA])
    with pytest.raises(InputError, match=r"specimen shape missing: .*\(the file's metadata do not give it\)"):
        read_test(path)
    with pytest.raises(InputError, match="specimen height missing"):
        read_test(path, column_map_from_options(None, diameter_mm=50))


# ----------------------------------------------------------------------------- the pieces


@pytest.mark.parametrize("name, words, unit", [
    ("Compression (mm)", "Compression", "mm"), ("Stress (kPa)", "Stress", "kPa"), ("Strain [-]", "Strain", "1"),
    ("Strain [%]", "Strain", "%"), ("Load [N]", "Load", "N"), ("Weg in mm", "Weg", "mm"), ("Strain %", "Strain", "%"),
    ("Spannung in N/mm²", "Spannung", "N/mm2"), ("F / N", "F", "N"), ("Load, kN", "Load", "kN"),
    ("Strain (engineering) (%)", "Strain (engineering)", "%"), ("Sample A", "Sample A", None), ("Load 1", "Load 1", None),
])
def test_units_from_names(name, words, unit):
    assert unit_from_name(name) == (words, unit)


@pytest.mark.parametrize("name, role, quantity, kind", [
    ("Compression (mm)", "axial", "displacement", None), ("Crosshead position (mm)", "axial", "displacement", None),
    ("Deformation (%)", "axial", "strain", None), ("Stauchung in %", "axial", "strain", None),
    ("Stauchung in mm", "axial", "displacement", None), ("Wahre Dehnung", "axial", "strain", "true"),
    ("Compressive stress (MPa)", "load", "stress", None), ("Standardkraft in N", "load", "force", None),
    ("True stress (MPa)", "load", "stress", "true"), ("Zeit in s", "time", "time", None), ("Prüfzeit", "time", "time", None),
    ("Transverse strain (%)", "lateral", "lateral", None), ("Querdehnung", "lateral", "lateral", None),
    ("Diameter change (mm)", "lateral", "lateral", None), ("F / N", "load", "force", None),
])
def test_columns_recognised_by_name(name, role, quantity, kind):
    cand = classify_column(name)
    assert (cand.role, cand.quantity, cand.kind) == (role, quantity, kind)


@pytest.mark.parametrize("name", ["Load rate (N/s)", "Extension (mm/min)", "Sample", "Preload (N)", "Strain energy (J)"])
def test_columns_not_taken(name):
    assert classify_column(name) is None


@pytest.mark.parametrize("rows, shape, width_mm, height_mm", [
    ([["Cylinder Diameter: 50mm"], ["Height", "30 mm"]], "cylinder", 50, 30),
    ([["Specimen diameter = 5 cm"], ["Height, 3 cm"]], "cylinder", 50, 30),
    ([["Shape: cube"], ["Side (mm)", 40.0], ["Thickness", "20", "mm"]], "cube", 40, 20),
    ([["Durchmesser", "50,5", "mm"], ["Höhe: 29,8 mm"]], "cylinder", 50.5, 29.8),
    ([["Platen diameter: 150 mm"], ["Diameter 50 mm"], ["Final height: 10 mm"], ["Height: 30 mm"]], "cylinder", 50, 30),
])
def test_geometry_from_metadata(rows, shape, width_mm, height_mm):
    found, _meta, _notes = read_geometry(rows, list(range(1, len(rows) + 1)))
    spec = ColumnMap().specimen_for(__import__("pathlib").Path("x.csv"), found)
    assert spec.shape == shape
    assert spec.width == pytest.approx(width_mm * 1e-3) and spec.height == pytest.approx(height_mm * 1e-3)
