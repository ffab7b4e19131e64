"""read_trajectory_csv: the layout ``ioc generate`` writes, and every way a file can be wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from armcap._cli import main
from armcap.datasets import TrajectoryCsvError, read_trajectory_csv

HEADER = "t_s,tcp_x_m,tcp_y_m,tcp_z_m"


def test_reads_columns_skipping_blank_and_comment_lines(tmp_path: Path) -> None:
    path = tmp_path / "ok.csv"
    path.write_text(
        f"# made by hand\n{HEADER},arm_angle_rad\n\n0,0.1,0.2,0.3,\n0.5,0.4,0.5,0.6,nan\n"
    )
    table = read_trajectory_csv(path)
    assert list(table.columns) == [*HEADER.split(","), "arm_angle_rad"]
    np.testing.assert_array_equal(table["t_s"], [0.0, 0.5])
    np.testing.assert_array_equal(table.stack(("tcp_x_m", "tcp_z_m")), [[0.1, 0.3], [0.4, 0.6]])
    assert np.isnan(table["arm_angle_rad"]).all()  # empty cell and "nan": NaN
    assert table.lines.tolist() == [4, 5]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", r"empty trajectory CSV: expected a header row with the columns t_s, tcp_x_m"),
        ("\n\n# only a comment\n", r"empty trajectory CSV"),
        (f"{HEADER}\n", r"needs at least 2 rows, has 0"),
        (f"{HEADER}\n0,1,2,3\n", r"needs at least 2 rows, has 1"),
        ("t_s,tcp_x_m\n0,1\n1,2\n", r"lacks the column\(s\) 'tcp_y_m', 'tcp_z_m'"),
        (f"{HEADER},t_s\n0,1,2,3,0\n1,2,3,4,1\n", r"line 1: column 't_s' appears twice"),
        (f"{HEADER}\n0,1,2,3\n1,2,3\n", r"line 3: 3 values, the header has 4 columns"),
        (f"{HEADER}\n0,1,2,3\n1,a,3,4\n", r"line 3, column 'tcp_x_m': 'a' is not a number"),
        (
            f"{HEADER}\n0,1,2,3\n1,2,3,4\n0.5,2,3,4\n",
            r"line 4: 't_s' does not increase \(0.5 after 1\)",
        ),
        (f"{HEADER}\n0,1,2,3\n0,2,3,4\n", r"line 3: 't_s' does not increase"),
        (f"{HEADER}\nnan,1,2,3\n1,2,3,4\n", r"line 2: 't_s' is not a finite number"),
        (
            f"{HEADER}\n0,1,2,3\n1,2,,4\n2,2,nan,4\n",
            r"line 3: 'tcp_y_m' is not a finite number \(2 row",
        ),
    ],
)
def test_bad_files_name_the_line_and_column(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(TrajectoryCsvError, match=message) as info:
        read_trajectory_csv(path)
    assert str(info.value).startswith(f"{path}: ")


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryCsvError, match=r"missing\.csv: no such trajectory CSV"):
        read_trajectory_csv(tmp_path / "missing.csv")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(TrajectoryCsvError, match=r"not a trajectory CSV \(not UTF-8 text"):
        read_trajectory_csv(binary)
    with pytest.raises(TrajectoryCsvError, match=r"cannot read trajectory CSV"):
        read_trajectory_csv(tmp_path)  # a directory


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "empty reference CSV"),
        (f"{HEADER}\n0,nan,2,3\n1,2,3,4\n", "line 2: 'tcp_x_m' is not a finite number"),
        (
            f"{HEADER},tcp_qw,tcp_qx,tcp_qy,tcp_qz\n0,0.3,0,0.3,1,0,0,0\n1,0.4,0,0.3,nan,0,0,0\n",
            "line 3: the TCP quaternion",
        ),
    ],
)
def test_ioc_fit_reports_a_bad_reference_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, message: str
) -> None:
    path = tmp_path / "ref.csv"
    path.write_text(content)
    assert main(["ioc", "fit", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("armcap ioc: error: ") and message in err
    assert "Traceback" not in err and len(err.splitlines()) == 1
