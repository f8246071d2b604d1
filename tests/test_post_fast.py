"""The fast paths of the post-processors agree with the general code they bypass.

Writers: :func:`ofpcomp.post._common.fixed_strings` (joint values laid out from integers) must
give exactly the ``%``-formatting text, and :func:`~ofpcomp.post._common.fixed_values` exactly
``float`` of that text. Readers: the FANUC reader reads plain motion lines and plain joint
records in bulk (:data:`~ofpcomp.post._fanuc_ls_reader._PLAIN_MOTION`,
``_fast_positions``); with both switched off every line goes through the line parser, and the
result (points, settings, warnings, errors) must be the same -- for our files, for edited
variants of them and for the real controller samples in ``samples/fanuc_ls``.
"""

from __future__ import annotations

import re
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from ofpcomp.base import InputError
from ofpcomp.post import ProgramSpec, read_program, write_program
from ofpcomp.post import _fanuc_ls_reader as fanuc_ls_reader
from ofpcomp.post import fixed_strings, fixed_values, format_fixed, round_fixed


def _reference_strings(values, decimals, drop_leading_zero, width):
    """The text one value at a time, with Python's % formatting."""
    out = []
    for x in round_fixed(values, decimals).ravel().tolist():
        s = f"%.{decimals}f" % x + ("." if decimals == 0 else "")
        if drop_leading_zero and 0.0 < abs(x) < 1.0:
            s = s.replace("0.", ".", 1)
        out.append(s.rjust(width))
    return out


def _values(rng, n):
    v = rng.normal(0.0, 10.0 ** rng.uniform(-7, 11), n)
    v[rng.random(n) < 0.15] = 0.0
    v[rng.random(n) < 0.1] *= -1e-7                      # rounds to -0.0
    ties = rng.random(n) < 0.2                           # halfway cases of a few decimals
    v[ties] = (np.round(v[ties], 3) + 0.0005 * rng.choice([-1, 1], ties.sum()))
    return v


@pytest.mark.parametrize("decimals", range(10))
def test_fixed_strings_match_percent_formatting(decimals):
    rng = np.random.default_rng(100 + decimals)
    special = np.array([0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 0.999995, -0.999995, 5e-6, -5e-6, 4.9e-6,
                        1e-12, 9.999995, 99999.5, -99999.5, 359.999996, 2.5, -2.5, 0.125,
                        1.5e15, -3.2e17, 2.0 ** 50 / 10 ** decimals, 1e20])
    for trial in range(30):
        v = np.concatenate([special, _values(rng, 300)]) if trial == 0 else _values(rng, 300)
        for drop in (False, True):
            for width in (0, 3, 7 + decimals, 30):
                want = _reference_strings(v, decimals, drop, width)
                assert fixed_strings(v, decimals, drop, width) == want
            assert format_fixed(v.reshape(-1, 1), decimals, drop).ravel().tolist() == \
                _reference_strings(v, decimals, drop, 0)
        text = _reference_strings(v, decimals, False, 0)
        assert np.array_equal(fixed_values(v, decimals), [float(s) for s in text])


def test_fixed_strings_shapes_and_limits():
    assert fixed_strings(np.zeros((0, 6)), 5) == []
    assert format_fixed(np.array([[0.5, -2.0]]), 2, True).tolist() == [[".50", "-2.00"]]
    with pytest.raises(InputError):
        fixed_strings(np.ones(3), 10)


# ----------------------------------------------------------------------------------------------
# FANUC reader


def _general_only(monkeypatch):
    """Switch both FANUC fast paths off: every line goes through the line parser."""
    monkeypatch.setattr(fanuc_ls_reader, "_PLAIN_MOTION", re.compile(r"(?!)"))
    monkeypatch.setattr(fanuc_ls_reader, "_fast_positions", lambda *a: None)


def _outcome(path):
    """Everything a read gives, comparable with ==; an InputError as its message."""
    try:
        r = read_program(path)
    except InputError as exc:
        return ("error", str(exc))
    arrays = {k: (v.dtype.str, np.nan_to_num(v, nan=-7.0).tolist()) for k, v in vars(r).items()
              if isinstance(v, np.ndarray) and k != "speed"}   # NaN: Cartesian rows
    return (arrays, r.speed.dtype.str, np.nan_to_num(r.speed, nan=-1.0).tolist(), r.name,
            r.comment, r.uframe, r.utool, [str(f) for f in r.files], r.warnings)


def _fast_and_general(monkeypatch, path):
    fast = _outcome(path)
    with monkeypatch.context() as m:
        _general_only(m)
        general = _outcome(path)
    assert fast == general, path.name
    return fast


def _edits(text: str) -> dict[str, str]:
    """Edited variants of a written .LS text that exercise the merge of fast and general lines."""
    lines = text.split("\n")
    mn = lines.index("/MN")
    pos = lines.index("/POS")

    def at(i, new):                                     # replace line i
        return "\n".join(lines[:i] + [new] + lines[i + 1:])

    def insert(i, new):
        return "\n".join(lines[:i] + new + lines[i:])

    first_motion = mn + 4                               # J P[1]
    return {
        "blank_lines": insert(first_motion + 4, ["", "   "]).replace("};\nP[3]{", "};\n\nP[3]{"),
        "frame_change": insert(first_motion + 6, ["  99:  UFRAME_NUM=4 ;"]),
        "tool_first": insert(first_motion + 3, ["  99:  UTOOL_NUM=7 ;"]),
        "both_frames": "\n".join(lines[:first_motion + 3] + ["  98:  UTOOL_NUM=7 ;"]
                                 + lines[first_motion + 3:first_motion + 6]
                                 + ["  99:  UFRAME_NUM=0 ;"] + lines[first_motion + 6:]),
        "continuation": insert(first_motion + 2, ["  97:  WAIT R[1]", "    :  =1 ;"]),
        "cont_after_plain": insert(first_motion + 2, ["  97:  WAIT R[1]"]).replace(
            lines[first_motion + 3], lines[first_motion + 3] + "\n    :  =1 ;", 1),
        "remarks_control": insert(first_motion + 5, ["  96:  !edge ;", "  97:  JMP LBL[1] ;",
                                                     "  98:  LBL[1] ;", "  99:  // old ;"]),
        "undefined_p": at(first_motion + 4, "   5:L P[99] 50mm/sec CNT100    ;"),
        "repeat_p": at(first_motion + 4, "   5:L P[2] 50mm/sec CNT100    ;"),
        "lower_case": at(first_motion + 1, "   2:l p[2] 50mm/sec cnt100    ;"),
        "options": at(first_motion + 2, "   3:L P[3] 50mm/sec CNT100 ACC50 Offset,PR[1]    ;"),
        "pr_motion": at(first_motion + 2, "   3:L PR[3] 50mm/sec CNT100    ;"),
        "register_speed": at(first_motion + 2, "   3:L P[3] R[5]mm/sec FINE    ;"),
        "fraction_speed": at(first_motion + 2, "   3:L P[3] 40.5mm/sec FINE    ;"),
        "circular": at(first_motion + 2, "   3:C P[3]    ").replace(
            lines[first_motion + 3], "    :  P[4] 50mm/sec CNT100    ;\n" + lines[first_motion + 3],
            1),
        "call_missing": insert(first_motion + 2, ["  99:  CALL NOT_THERE ;"]),
        "line_count": text.replace("LINE_COUNT\t= ", "LINE_COUNT\t= 1", 1),
        "cartesian": text.replace(
            "   GP1:\n\tUF : 1, UT : 1,\t\n\tJ1=", "   GP1:\n\tUF : 1, UT : 1,\t\tCONFIG : 'N U T, 0, 0, "
            "0',\n\tX = 1.0 mm, Y = 2.0 mm, Z = 3.0 mm,\n\tW = 0 deg, P = 0 deg, R = 0 deg\n};\nP[99]{"
            "\n   GP1:\n\tUF : 1, UT : 1,\t\n\tJ1=", 1),
        "second_group": text.replace("deg\n};\nP[2]{", "deg\n   GP2:\n\tUF : 1, UT : 1,\n\tJ1= 5 "
                                     "deg\n};\nP[2]{", 1),
        "uf_f": text.replace("UF : 1, UT : 1,", "UF : F, UT : 1,", 1),
        "unpadded": re.sub(r"J(\d)= +", r"J\1 = ", text),
        "duplicate_p": text.replace("P[2]{", "P[1]{", 1),
        "unused_p": at(first_motion + 4, "   5:L P[3] 50mm/sec CNT100    ;"),
        "no_end": text.replace("/END\n", ""),
        "after_end": text + "junk\n",
        "preamble": "junk\n" + text,
        "two_prog": text.replace("/ATTR", "/PROG  OTHER\n/ATTR", 1),
        "two_mn": text.replace("/POS\n", "/MN\n/POS\n", 1),
        "no_mn": text.replace("/MN\n", "", 1),
        "bad_mn_line": at(first_motion + 4, "   this is not a line"),
        "empty_mn": "\n".join(lines[:mn + 1] + lines[pos:]),
        "crlf": text.replace("\n", "\r\n"),
        "tabs_and_comments": at(first_motion + 1, "\t2:L P[2:\"edge\"] 50mm/sec CNT100\t;").replace(
            "P[2]{", 'P[2:"edge"]{', 1),
    }


@pytest.fixture()
def fanuc_text(tmp_path):
    q = np.random.default_rng(5).uniform(-200, 200, (12, 6))
    q[3, 2], q[4, 4] = 0.4, -0.00001
    out = write_program("fanuc-ls", q, ProgramSpec(name="fast", comment="fast path check",
                                                   uframe=1, utool=1, speed_mm_s=50,
                                                   date=datetime(2024, 1, 2)), tmp_path / "w")
    return out.paths[0].read_text()


def test_fanuc_fast_paths_agree_on_edited_files(monkeypatch, tmp_path, fanuc_text):
    outcomes = {}
    for name, text in _edits(fanuc_text).items():
        path = tmp_path / name / "FAST.LS"
        path.parent.mkdir()
        path.write_bytes(text.encode("ascii"))
        outcomes[name] = _fast_and_general(monkeypatch, path)
    # the variants do reach the paths they are meant for
    errors = {k for k, v in outcomes.items() if v[0] == "error"}
    assert errors == {"undefined_p", "duplicate_p", "preamble", "two_prog", "two_mn",
                      "no_mn", "bad_mn_line", "empty_mn"}
    # a Cartesian record among joint ones: a mixed program (issue 14)
    assert outcomes["cartesian"][0]["cartesian"][1].count(True) == 1
    warnings = {k: "\n".join(v[-1]) for k, v in outcomes.items() if k not in errors}
    assert "stored with UF 1 but UFRAME_NUM=4" in warnings["frame_change"]
    first, second = [w for w in warnings["both_frames"].split("\n") if "stored with" in w]
    assert "UT 1 but UTOOL_NUM=7" in first and "UF 1 but UFRAME_NUM=0" in second
    assert "P[] defined but not moved to: 5" in warnings["unused_p"]
    assert "LINE_COUNT = 1" in warnings["line_count"]
    assert outcomes["fraction_speed"][2][2] == 40.5
    assert outcomes["register_speed"][2][2] == -1.0
    assert outcomes["blank_lines"][0]["joints_deg"] == outcomes["crlf"][0]["joints_deg"]


def test_fanuc_fast_paths_agree_on_split_and_joint_programs(monkeypatch, tmp_path):
    rng = np.random.default_rng(6)
    q = rng.uniform(-1.5, 1.5, (60, 6))
    for k, spec in enumerate([ProgramSpec(name="split", max_lines=9, cnt=None),
                              ProgramSpec(name="joint", motion="joint", joint_speed_pct=33,
                                          uframe=0, utool=2, decimals=3),
                              ProgramSpec(name="frac", speed_mm_s=rng.uniform(1, 90, 60),
                                          decimals=0)]):
        out = write_program("fanuc-ls", q, spec, tmp_path / str(k))
        got = _fast_and_general(monkeypatch, out.paths[0])
        assert np.array_equal(got[0]["joints_deg"][1], out.joints_deg)


def test_fanuc_fast_paths_agree_on_controller_samples(monkeypatch, samples_dir):
    samples = sorted((samples_dir / "fanuc_ls").glob("*.[lL][sS]"))
    assert samples
    got = {path.name: _fast_and_general(monkeypatch, path) for path in samples}
    # TEST_RECORD.LS holds joint positions, the others Cartesian ones (TMPA.LS both): all read
    assert not [name for name, v in got.items() if v[0] == "error"]
    assert not any(got["TEST_RECORD.LS"][0]["cartesian"][1])
    assert sum(all(v[0]["cartesian"][1]) for v in got.values()) >= 4


def test_fanuc_positions_table_behaves_like_the_record_dict(monkeypatch, fanuc_text):
    lines = fanuc_text.split("\n")
    start, stop = lines.index("/POS") + 1, lines.index("/END")
    lines[start + 12:start + 12] = ["", "  "]            # blank lines between records 2 and 3
    exact = fanuc_ls_reader._JOINT_RECORD_EXACT.split("\n".join(lines[start:stop + 2]))
    assert len(exact) == 10 * 12 + 1 and not "".join(exact[::10]).strip()   # the quick pattern
    table = fanuc_ls_reader._fast_positions(lines, start, stop + 2)
    assert sorted(table) == list(range(1, 13)) and 5 in table and 13 not in table
    monkeypatch.setattr(fanuc_ls_reader, "_fast_positions", lambda *a: None)
    slow = fanuc_ls_reader._parse_positions(Path("x.LS"), lines, start, stop + 2,
                                            fanuc_ls_reader.PointRecorder())
    assert isinstance(slow, dict) and sorted(slow) == sorted(table)
    for p in range(1, 13):
        a, b = table[p], slow[p]
        assert (a.line, a.uf, a.ut, a.joints) == (b.line, b.uf, b.ut, b.joints)
    assert table.rows(np.array([3, 1, 12])).tolist() == [2, 0, 11]
    assert table.rows(np.array([3, 13])) is None


# ----------------------------------------------------------------------------------------------
# CSV reader


def _fast_equals_slow(monkeypatch, tmp_path, variants: dict, outcome, module, fast: str,
                      declined=None) -> dict:
    """``outcome`` of every variant text (written as a .csv file) with the reader's bulk path
    ``module.fast`` on and switched off (returning ``declined`` for every input): the same."""
    seen = {}
    for name, text in variants.items():
        path = tmp_path / f"{name}.csv"
        path.write_bytes(text.encode("utf-8"))
        seen[name] = outcome(path)
        with monkeypatch.context() as m:
            m.setattr(module, fast, lambda *a: declined)
            assert outcome(path) == seen[name], name
    return seen


def test_csv_bulk_rows_agree_with_the_row_reader(monkeypatch, tmp_path):
    from ofpcomp.post import _csv as program_csv

    rng = np.random.default_rng(8)
    out = write_program("csv", rng.uniform(-2, 2, (20, 6)), ProgramSpec(
        targets_xyzwpr=rng.uniform(-900, 900, (20, 6))), tmp_path / "w" / "p.csv")
    text = out.paths[0].read_text()
    head, *rows = text.splitlines()
    variants = {
        "plain": text,
        "joints_only": "j1,j2,j3,j4,j5,j6\n" + "\n".join(",".join(r.split(",")[:6]) for r in rows),
        "reordered": "J6, j5 ,j4,j3,j2,j1\n1,2,3,4,5,6\n-1e2,+.5,5.,1.e3,0,-0\n",
        "spaces": "j1,j2,j3,j4,j5,j6\n 1 ,\t2,3 ,4,5,6\u2003\n",
        "comment": text.replace(rows[3], "# note\n" + rows[3]),
        "blank": text.replace(rows[3], "\n" + rows[3]),
        "extra_column": "j1,j2,j3,j4,j5,j6,speed\n1,2,3,4,5,6,fast\n",
        "partial_targets": "j1,j2,j3,j4,j5,j6,x\n1,2,3,4,5,6,7\n",
        "not_number": text.replace(rows[2].split(",")[1], "1e", 1),
        "underscore": "j1,j2,j3,j4,j5,j6\n1_0,2,3,4,5,6\n",
        "infinite": "j1,j2,j3,j4,j5,j6\n1e999,2,3,4,5,6\n",
        "infinite_target": head + "\n" + rows[0].rsplit(",", 1)[0] + ",1e999\n",
        "cell_count": text.replace(rows[5], rows[5] + ",1"),
        "missing_cell": text.replace(rows[5], rows[5].rsplit(",", 1)[0]),
        "empty_cell": "j1,j2,j3,j4,j5,j6\n1,,3,4,5,6\n",
        "header_only": head + "\n",
        "crlf_bom": "\ufeff" + text.replace("\n", "\r\n"),
    }
    seen = _fast_equals_slow(monkeypatch, tmp_path, variants, _outcome, program_csv, "_fast_rows")
    assert seen["plain"][0]["joints_deg"][1] == out.joints_deg.tolist()
    assert program_csv._fast_rows(rows, 12, list(range(6)), list(range(6, 12))) is not None
    assert seen["reordered"][0]["joints_deg"][1][1] == [0.0, 0.0, 1000.0, 5.0, 0.5, -100.0]
    assert {k for k, v in seen.items() if v[0] == "error"} == {
        "not_number", "underscore", "infinite", "cell_count", "missing_cell", "empty_cell",
        "header_only"}


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_byte_lines_are_the_lines_splitlines_gives(monkeypatch, tmp_path):
    """``text_lines``: an ASCII text with \\n breaks only is kept as its bytes (ByteLines),
    any other as the list; both are ``read_text``'s lines, sliced, indexed and iterated across
    block boundaries; the CSV reader gives the same through either."""
    from ofpcomp.post import _common
    from ofpcomp.post import _csv as program_csv

    monkeypatch.setattr(_common.ByteLines, "BLOCK", 3)
    rng = np.random.default_rng(3)
    texts = ["", "\n", "\n\n", "a", "a\n", "a\nb", "\na\n\nb\n\n", "x,1\n" * 7 + "y"]
    texts += ["".join(rng.choice(list("ab,1\n "), int(k))) for k in rng.integers(0, 40, 200)]
    for text in texts:
        got = _common.text_lines(text.encode())
        assert isinstance(got, _common.ByteLines)
        want = _common.read_text(_write_bytes(tmp_path / "t.txt", text.encode()))
        assert want == text.splitlines() and len(got) == len(want) and list(got) == want and [got[i] for i in
                                                                range(len(want))] == want
        for a, b in ((0, None), (1, None), (2, 5), (-3, None), (4, 2)):
            assert list(got[a:b]) == want[a:b]
        assert list(got[1:][1:]) == want[1:][1:] and got[::2] == want[::2]
    for text in ("a\r\nb", "a\rb\n", "a\x0bb", "a\x1cb", "\ufeffa\nb", "\u00e9\nb", "a\x85b"):
        got = _common.text_lines(text.encode())
        assert not isinstance(got, _common.ByteLines) and got == _common.read_text(
            _write_bytes(tmp_path / "t.txt", text.encode()))
    out = write_program("csv", rng.uniform(-2, 2, (20, 6)), ProgramSpec(), tmp_path / "p.csv")
    text = out.paths[0].read_text()
    head, *rows = text.splitlines()
    for k, variant in enumerate([text, text.replace(rows[4], "# c\n" + rows[4]),
                                 text.replace(rows[9], rows[9] + ",1"), head + "\n"]):
        path = tmp_path / f"v{k}.csv"
        path.write_text(variant)
        seen = _outcome(path)
        with monkeypatch.context() as m:
            m.setattr(program_csv, "text_lines", _common._lines_of)
            assert _outcome(path) == seen, k


# ----------------------------------------------------------------------------------------------
# FANUC reader: the column-wise path of joint records in this writer's layout


def _regex_only(monkeypatch):
    """Switch the column-wise path off: records go through the regex fast path."""
    monkeypatch.setattr(fanuc_ls_reader, "_fixed_positions", lambda *a: None)


def _pos_edits(text: str) -> dict[str, str]:
    """Edits of the /POS records that the column-wise path must decline or read alike."""
    first = re.search(r"\tJ1= *(-?\d*\.\d+) deg", text)
    j1 = first.group(1)
    at = first.start(1)
    width = len(first.group(0)) - len("\tJ1= deg")

    def value(new):                                     # the first J1 value, right-aligned
        return text[:first.start(0)] + "\tJ1=" + new.rjust(width) + " deg" + text[first.end(0):]

    return {
        "plain": text,
        "wider": value("1234567.12345"),                # one line longer: regex path
        "shifted_point": value("12.3456"),              # same width, the point elsewhere
        "no_fraction": value("12."),
        "two_minus": value("--12.50000"),
        "minus_inside": value("1-2.50000"),
        "space_inside": value("1 2.50000"),
        "plus": value("+12.50000"),
        "nan": value("nan"),
        "exponent": value("1.2e+02"),
        "letters": value("12.5x000"),
        "arabic_digit": text[:at] + "\u0661" + text[at + 1:],
        "negative_zero": value("-.00000"),
        "minus_point": value("-.50000"),
        "all_fraction": value(".12345"),
        "many_digits": value("12345678901.123456"),
        "missing_j6": re.sub(r",\tJ6= *-?\d*\.\d+ deg", "", text, count=1),
        "frames": text.replace("UF : 1, UT : 1,", "UF : 2, UT : 1,", 1),
        "comment_p": text.replace("P[2]{", 'P[2:"x"]{', 1),
        "gp_space": text.replace("   GP1:", "  GP1:", 1),
        "record_end": text.replace("deg\n};", "deg\n} ;", 1),
        "duplicate": text.replace("P[2]{", "P[1]{", 1),
        "descending": text.replace("P[1]{", "P[99]{", 1).replace("P[1] ", "P[99] ", 1),
        "tab_in_text": text.replace(",\tJ2=", ", J2=", 1),
        "j_renamed": text.replace("\tJ5=", "\tJ7=", 1),
        "crlf": text.replace("\n", "\r\n"),
    } | {"j1_" + j1.strip(): text}


def test_fanuc_column_wise_records_agree_with_the_regex_and_line_paths(monkeypatch, tmp_path):
    q = np.random.default_rng(9).uniform(-200, 200, (14, 6))
    q[3, 2], q[4, 4], q[5, 1], q[6, 0] = 0.4, -0.00001, -0.000001, -359.999999
    q[7] = [0.0, -0.0, 1e-6, -0.5, 0.5, 99.999995]
    out = write_program("fanuc-ls", q, ProgramSpec(name="cols", uframe=1, utool=1,
                                                   speed_mm_s=50, date=datetime(2024, 1, 2)),
                        tmp_path / "w")
    text = out.paths[0].read_text()
    lines = text.split("\n")
    start, stop = lines.index("/POS") + 1, lines.index("/END")
    assert fanuc_ls_reader._fixed_positions(lines, start, stop) is not None   # taken for ours
    outcomes = {}
    for name, body in _pos_edits(text).items():
        path = tmp_path / name / "COLS.LS"
        path.parent.mkdir()
        path.write_bytes(body.encode("utf-8"))
        fast = _fast_and_general(monkeypatch, path)
        with monkeypatch.context() as m:
            _regex_only(m)
            assert _outcome(path) == fast, name
        outcomes[name] = fast
    assert np.array_equal(outcomes["plain"][0]["joints_deg"][1], out.joints_deg)
    for name in ("plain", "negative_zero", "minus_point"):          # the same doubles, signs too
        path = tmp_path / name / "COLS.LS"
        fast = read_program(path).joints_deg
        with monkeypatch.context() as m:
            _regex_only(m)
            assert read_program(path).joints_deg.tobytes() == fast.tobytes(), name
    assert np.signbit(read_program(tmp_path / "negative_zero" / "COLS.LS").joints_deg[0, 0])
    errors = {k: v[1] for k, v in outcomes.items() if v[0] == "error"}
    assert set(errors) == {"two_minus", "minus_inside", "space_inside", "nan", "letters",
                           "missing_j6", "duplicate", "j_renamed"}, errors
    for name, message in errors.items():                            # file and line named
        assert "COLS.LS" in message and re.search(r":\d+", message), (name, message)
    assert outcomes["wider"][0]["joints_deg"][1][0][0] == 1234567.12345
    assert outcomes["shifted_point"][0]["joints_deg"][1][0][0] == 12.3456
    assert outcomes["many_digits"][0]["joints_deg"][1][0][0] == 12345678901.123456


def test_fanuc_column_wise_values_are_float_of_their_text():
    rng = np.random.default_rng(10)
    for decimals in (1, 3, 5, 8):
        v = np.round(rng.normal(0, 10.0 ** rng.uniform(-3, 4, 3000)), decimals)
        v[:5] = [0.0, -0.0, 10.0 ** -decimals, -10.0 ** -decimals, 0.5]
        text = [(f"%{8 + decimals}.{decimals}f" % x).replace("0.", ".", 1)
                if 0 < abs(x) < 1 or x == 0 else f"%{8 + decimals}.{decimals}f" % x for x in v]
        width = max(map(len, text))
        rows = ["\tJ1=" + "deg,\tJ2=".join([t.rjust(width) + " "] * 2) + "deg,\tJ3=" +
                text[i].rjust(width) + " deg," for i, t in enumerate(text)]
        got = fanuc_ls_reader._fixed_columns(rows, fanuc_ls_reader._FIXED_JOINTS[0])
        want = np.array([float(t) for t in text])
        assert got is not None and got[:, 0].tobytes() == want.tobytes()


# ----------------------------------------------------------------------------------------------
# Tool-path CSV reader: blocks of lines at once


def _path_outcome(path):
    from ofpcomp.paths import read

    try:
        tp = read(path)
    except InputError as exc:
        return ("error", str(exc))
    return ({k: v.tobytes() for k, v in vars(tp).items() if isinstance(v, np.ndarray)},
            tp.comments, tp.warnings)


def test_path_csv_blocks_agree_with_the_row_reader(monkeypatch, tmp_path):
    from ofpcomp.paths import _csv as path_csv

    rng = np.random.default_rng(11)
    rows = [",".join(f"{v:.6f}" for v in r) for r in rng.uniform(-500, 500, (40, 6))]
    body = "\n".join(rows)
    feed = "\n".join(f"{r},{f}" for r, f in zip(rows, rng.uniform(1, 90, 40).round(3)))
    variants = {
        "plain": "x,y,z,i,j,k\n" + body + "\n",
        "no_last_newline": "x,y,z,i,j,k\n" + body,
        "semicolon": "x;y;z;i;j;k\n" + body.replace(",", ";"),
        "tab": "x\ty\tz\ti\tj\tk\n" + body.replace(",", "\t"),
        "spaces": "x,y,z,i,j,k\n" + body.replace(",", " , ").replace("\n", "  \n\t"),
        "comment": "# cam\nx,y,z,i,j,k\n" + body.replace(rows[9], "# mid\n" + rows[9]),
        "blank": "x,y,z,i,j,k\n" + body.replace(rows[9], "\n  \n" + rows[9]),
        "crlf_bom": "\ufeffx,y,z,i,j,k\r\n" + body.replace("\n", "\r\n"),
        "feed": "x,y,z,i,j,k,feed\n" + feed,
        "feed_empty": "x,y,z,i,j,k,feed\n" + feed.replace(rows[5] + ",", rows[5] + ", "),
        "kind": "kind,x,y,z,i,j,k\n" + "\n".join(("RAPID," if i % 7 == 0 else " feed ,") + r
                                                for i, r in enumerate(rows)),
        "kind_digits": "x,y,z,i,j,k,kind\n" + "\n".join(r + ",1" for r in rows),
        "extra_column": "x,y,z,i,j,k,tool\n" + "\n".join(r + ",3" for r in rows),
        "exponent": "x,y,z,i,j,k\n" + body.replace(rows[3].split(",")[0], "1.5E+02", 1),
        "control_edge": "x,y,z,i,j,k\n" + body.replace(rows[6], "\x0b" + rows[6] + "\x1c", 1),
        "not_number": "x,y,z,i,j,k\n" + body.replace(rows[12], rows[12] + "x", 1),
        "nan": "x,y,z,i,j,k\n" + body.replace(rows[12].split(",")[2], "nan", 1),
        "inf": "x,y,z,i,j,k\n" + body.replace(rows[12].split(",")[2], "-inf", 1),
        "underscore": "x,y,z,i,j,k\n" + body.replace(rows[12].split(",")[2], "1_0", 1),
        "unicode_digit": "x,y,z,i,j,k\n" + body.replace(rows[12].split(",")[2], "\u0661", 1),
        "cell_count": "x,y,z,i,j,k\n" + body.replace(rows[12], rows[12] + ",1", 1),
        "cells_balanced": "x,y,z,i,j,k\n" + body.replace(rows[12], rows[12] + ",1", 1)
                          .replace(rows[13], rows[13].rsplit(",", 1)[0], 1),
        "empty_cell": "x,y,z,i,j,k\n" + body.replace(rows[12].split(",")[2], "", 1),
        "zero_axis": "x,y,z,i,j,k\n" + body.replace(rows[20], "1,2,3,0,0,0", 1),
        "kind_bad": "x,y,z,i,j,k,kind\n" + "\n".join(r + ",FAST" for r in rows),
    }
    monkeypatch.setattr(path_csv, "_BLOCK_LINES", 8)   # blocks taken and declined side by side
    seen = _fast_equals_slow(monkeypatch, tmp_path, variants, _path_outcome, path_csv,
                             "_block_rows", declined=False)
    errors = {k: v[1] for k, v in seen.items() if v[0] == "error"}
    assert set(errors) == {"not_number", "nan", "inf", "underscore",
                           "cell_count", "cells_balanced", "empty_cell", "zero_axis",
                           "kind_bad"}, errors
    assert all(re.search(r"\.csv:\d+", m) for m in errors.values()), errors
    block = [r + "\n" for r in rows[:8]]
    assert path_csv._block_rows(block, ",", 6, -1, -1, path_csv.array("d"))   # taken for plain


def test_csv_plain_cells_are_the_doubles_float_gives():
    """numpy's text reader on plain cells (digits, point, sign, exponent) gives ``float``'s
    double for every cell ``float`` takes and declines (None) every row ``float`` refuses."""
    from ofpcomp.post import _csv as program_csv

    good = ["1e5", "-0", "+.5", "5.", "1.e3", "-1E-3", "0.1", "123456789.123456789", "1e-400",
            "1e999", "-1e999", "4.9e-324", "2.2250738585072014e-308", "9007199254740993", "00.5"]
    rng = np.random.default_rng(5)
    good += [repr(float(v)) for v in rng.normal(0, 1e3, 40)] + [f"{v:.4f}" for v in rng.normal(0, 1e3, 40)]
    for cell in good:
        row = f"{cell},1,2"
        got = program_csv._plain_cells([row], row, 3)
        assert got is not None, cell
        assert got[0, 0] == float(cell) and np.signbit(got[0, 0]) == np.signbit(float(cell)), cell
    for cell in ["1e", "e", "-", ".", "+", "1..2", "1-2", "--1", "1e5e", "", "1.2.3", "e5", "+-1"]:
        row = f"{cell},1,2"
        with pytest.raises(ValueError):
            float(cell)
        assert program_csv._plain_cells([row], row, 3) is None, cell
    assert program_csv._plain_cells(["1,2"], "1,2", 3) is None          # a cell short
    assert program_csv._plain_cells([" 1,2,3"], " 1,2,3", 3) is None    # a blank: float's path
