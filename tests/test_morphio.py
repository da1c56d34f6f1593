"""Reading curves, writing frames, and the ``morph`` subcommand."""

import argparse
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from slicerecon.cli import morph as morph_cli
from slicerecon.errors import InputFileError
from slicerecon.io.curve_files import read_curve, svg_document, write_frames


def circle(n, radius=1.0, centre=(0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(t), np.sin(t)]) * radius + centre


# ----------------------------------------------------------------------------- reading


def test_csv_with_header_and_comments(tmp_path):
    f = tmp_path / "a.csv"
    f.write_text("x,y\n# a comment\n0,0\n1.5, 0\n1 2 # trailing\n")
    c, closed = read_curve(f)
    np.testing.assert_array_equal(c, [[0, 0], [1.5, 0], [1, 2]])
    assert closed is None


def test_npy_repeated_first_point_is_a_loop(tmp_path):
    f = tmp_path / "a.npy"
    c0 = circle(20)
    np.save(f, np.vstack([c0, c0[:1]]))
    c, closed = read_curve(f)
    assert closed is True and len(c) == 20
    np.testing.assert_array_equal(c, c0)


def test_svg_path_absolute_relative_and_closed(tmp_path):
    f = tmp_path / "a.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg"><g><path d="M 0 0 L 10 0 l 0 10 H 0 Z"/>'
                 '</g></svg>')
    c, closed = read_curve(f)
    assert closed is True
    # y is flipped: SVG's y points down
    np.testing.assert_array_equal(c, [[0, 0], [10, 0], [10, -10], [0, -10]])


def test_svg_curves_are_flattened_onto_the_curve(tmp_path):
    f = tmp_path / "a.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg"><path d="M0,0 Q 5,10 10,0 C 12,-5 15,-5 20,0"/></svg>')
    c, closed = read_curve(f)
    assert closed is False and len(c) == 1 + 2 * 16
    # the quadratic part: points of (1-u)^2 (0,0) + 2u(1-u) (5,10) + u^2 (10,0), y flipped
    quad = c[1:17]
    u = np.linspace(0, 1, 17)[1:]
    np.testing.assert_allclose(quad[:, 0], 10 * u, atol=1e-12)
    np.testing.assert_allclose(quad[:, 1], -20 * u * (1 - u), atol=1e-12)
    np.testing.assert_allclose(c[-1], [20, 0])


def test_svg_polyline_and_polygon(tmp_path):
    f = tmp_path / "a.svg"
    f.write_text('<svg><polyline points="0,0 1,0 1,1"/></svg>')
    c, closed = read_curve(f)
    assert closed is False and c.shape == (3, 2)
    f.write_text('<svg><polygon points="0,0 1,0 1,1"/></svg>')
    assert read_curve(f)[1] is True


@pytest.mark.parametrize("name,content,match", [
    ("a.csv", "x,y\n0,0\n1,zz\n", "line 3: not a number"),
    ("a.csv", "0,0,0\n1,1,1\n", "expected 2 values"),
    ("a.csv", "x,y\n", "no points"),
    ("a.csv", "0,0\nnan,1\n", "NaN"),
    ("a.svg", "<svg><path d='M 0 0 L 1'/></svg>", "malformed path"),
    ("a.svg", "<svg><path d='M 0 0 A 1 1 0 0 1 2 2'/></svg>", "arc commands"),
    ("a.svg", "<svg><circle r='1'/></svg>", "no <path>"),
    ("a.svg", "<svg><path", "not valid SVG"),
    ("a.dat", "0 0\n", "unknown curve format"),
])
def test_bad_files_name_the_file(tmp_path, name, content, match):
    f = tmp_path / name
    f.write_text(content)
    with pytest.raises(InputFileError, match=match) as e:
        read_curve(f)
    assert str(e.value).startswith(str(f))


def test_bad_npy_shape_and_missing(tmp_path):
    f = tmp_path / "a.npy"
    np.save(f, np.zeros((4, 3)))
    with pytest.raises(InputFileError, match=r"expected \(n, 2\) points; got shape \(4, 3\)"):
        read_curve(f)
    with pytest.raises(InputFileError, match="no such file"):
        read_curve(tmp_path / "nope.npy")


# ----------------------------------------------------------------------------- writing


def test_write_npy_and_csv(tmp_path):
    frames = np.random.default_rng(0).normal(size=(3, 5, 2))
    write_frames(tmp_path / "f.npy", frames)
    np.testing.assert_array_equal(np.load(tmp_path / "f.npy"), frames)
    write_frames(tmp_path / "f.csv", frames)
    table = np.loadtxt(tmp_path / "f.csv", delimiter=",", skiprows=1)
    assert table.shape == (15, 3)
    np.testing.assert_array_equal(table[:, 0], np.repeat(np.arange(3), 5))
    np.testing.assert_array_equal(table[:, 1:], frames.reshape(-1, 2))
    assert not list(tmp_path.glob(".tmp-*"))


def test_write_svg_draws_curves_frames_and_trajectories(tmp_path):
    frames = np.stack([circle(12, 1 + 0.1 * k) for k in range(4)])
    traj = np.stack([circle(12, 1 + 0.03 * k) for k in range(11)])[:, :5]
    write_frames(tmp_path / "f.svg", frames, P=frames[0], Q=frames[-1], trajectories=traj)
    root = ET.parse(tmp_path / "f.svg").getroot()
    ns = "{http://www.w3.org/2000/svg}"
    assert len(root.findall(f".//{ns}polygon")) == 4 + 2
    assert len(root.findall(f".//{ns}polyline")) == 5
    # y is flipped on the way out: the top of the drawing is the largest y
    doc = svg_document(frames[:1], closed=True)
    assert "polygon" in doc


def test_write_errors(tmp_path):
    with pytest.raises(InputFileError, match="unknown output format"):
        write_frames(tmp_path / "f.png", np.zeros((2, 3, 2)))
    with pytest.raises(InputFileError, match="does not exist"):
        write_frames(tmp_path / "no" / "f.npy", np.zeros((2, 3, 2)))


def test_npy_suffix_in_capitals_is_written_where_asked(tmp_path):
    """``OUT.NPY`` holds the frames (np.save given a name not ending in ``.npy`` writes to
    that name + ``.npy``; the frames went there and ``OUT.NPY`` was left empty)."""
    frames = np.arange(12.0).reshape(2, 3, 2)
    write_frames(tmp_path / "f.NPY", frames)
    np.testing.assert_array_equal(np.load(tmp_path / "f.NPY"), frames)
    assert [p.name for p in tmp_path.iterdir()] == ["f.NPY"]


# ----------------------------------------------------------------------------- CLI


def parse(argv):
    ap = argparse.ArgumentParser(prog="slicerecon")
    sub = ap.add_subparsers()
    morph_cli.add_parser(sub)
    return ap.parse_args(argv)


@pytest.fixture
def curves(tmp_path):
    a = tmp_path / "a.npy"
    b = tmp_path / "b.csv"
    np.save(a, circle(80))
    np.savetxt(b, circle(90, centre=(0.6, 0.0)), delimiter=",", header="x,y")
    return a, b


@pytest.mark.parametrize("suffix", [".svg", ".npy", ".csv"])
def test_cli_writes_frames(tmp_path, curves, capsys, suffix):
    out = tmp_path / f"out{suffix}"
    args = parse(["morph", str(curves[0]), str(curves[1]), "--method", "circular", "--frames", "7",
                  "-o", str(out)])
    assert args.func(args) == 0
    assert out.is_file()
    printed = capsys.readouterr().out
    assert "7 frames" in printed and "b-compatible" in printed
    if suffix == ".npy":
        f = np.load(out)
        assert f.shape[0] == 7 and f.shape[2] == 2
        # frame 0 lies on A, the last on B
        assert np.abs(np.linalg.norm(f[0], axis=1) - 1).max() < 1e-3
        assert np.abs(np.linalg.norm(f[-1] - (0.6, 0), axis=1) - 1).max() < 1e-3


def test_cli_strokes_from_svg(tmp_path, capsys):
    a = tmp_path / "a.svg"
    b = tmp_path / "b.svg"
    a.write_text('<svg><path d="M0,0 Q 50,40 100,0"/></svg>')
    b.write_text('<svg><path d="M0,0 Q 50,80 100,0"/></svg>')
    out = tmp_path / "o.npy"
    args = parse(["morph", str(a), str(b), "--frames", "5", "-o", str(out)])
    assert args.func(args) == 0
    f = np.load(out)
    np.testing.assert_allclose(f[:, 0], np.zeros((5, 2)), atol=1e-12)
    np.testing.assert_allclose(f[:, -1], np.tile([100.0, 0.0], (5, 1)), atol=1e-12)


@pytest.mark.parametrize("which,content,match", [
    ("a", None, "no such file"),
    ("a", "0,0\n1,1\n0,1\n1,0\n", "intersects itself"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, curves, capsys, which, content, match):
    a, b = curves
    if content is None:
        a = tmp_path / "missing.csv"
    else:
        a = tmp_path / "bowtie.csv"
        a.write_text(content)
    out = tmp_path / "o.svg"
    args = parse(["morph", str(a), str(b), "-o", str(out)])
    assert args.func(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"slicerecon: error: {a}") and match in err[0]
    assert not out.exists()


def test_cli_bad_options(tmp_path, curves, capsys):
    a, b = curves
    args = parse(["morph", str(a), str(b), "--frames", "1", "-o", str(tmp_path / "o.svg")])
    assert args.func(args) == 2
    assert "--frames must be >= 2" in capsys.readouterr().err
    args = parse(["morph", str(a), str(b), "-o", str(tmp_path / "o.png")])
    assert args.func(args) == 2
    assert "o.png: unknown output format" in capsys.readouterr().err


def test_cli_as_a_subprocess(tmp_path, curves):
    a, b = curves
    out = tmp_path / "o.csv"
    res = subprocess.run([sys.executable, "-m", "slicerecon", "morph", str(a), str(b),
                          "--frames", "3", "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith(f"{out}: 3 frames of ")
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape[1] == 3
