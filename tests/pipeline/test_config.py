"""Typed TOML inputs: settings.toml and movie.toml say what is wrong, typos included."""

import pytest

from hullrec.config import ReconstructionConfig
from pipeline.config import read_config
from pipeline.errors import InputError
from pipeline.moviedir import read_movie_toml


def test_settings_in_their_table_or_at_top_level(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text("[reconstruction]\nvoxel_mm = 0.04\nmax_gap_frames = 0\n")
    b.write_text("voxel_mm = 0.04\nmax_gap_frames = 0\n")
    assert read_config(a) == read_config(b) == ReconstructionConfig(voxel_mm=0.04,
                                                                     max_gap_frames=0)
    assert read_config(None) == ReconstructionConfig()


@pytest.mark.parametrize("text, message", [
    ("voxel_mmm = 0.04\n", r"unknown setting\(s\) voxel_mmm \(known: voxel_mm, "),
    ("voxel_mm = 0.04\n[reconstruction]\nlevels = 4\n",
     "voxel_mm outside the .reconstruction. table"),
    ("reconstruction = 3\n", "reconstruction must be a table"),
    ("[reconstruction]\nvoxel_mm = nan\n", "voxel_mm must be a finite number"),
    ("[reconstruction]\nvoxel_mm = inf\n", "voxel_mm must be a finite number"),
    ("[reconstruction]\nvoxel_mm = 0\n", "voxel_mm must be positive, got 0"),
    ("[reconstruction]\nmax_gap_frames = -1\n", "max_gap_frames must be ≥ 0, got -1"),
    ("[reconstruction]\nlevels = 2.5\n", "levels must be an integer"),
    ("[reconstruction]\nhinge_frames = inf\n", "hinge_frames must be"),
    ("[reconstruction]\nvoxel_mm = \"big\"\n", "voxel_mm must be a number"),
])
def test_bad_settings(tmp_path, text, message):
    _one_line_error(read_config, tmp_path / "settings.toml", text, message)


def _one_line_error(read, path, text: str, message: str) -> None:
    """``read(path)`` of a file holding ``text`` fails with one line naming the file."""
    path.write_text(text)
    with pytest.raises(InputError, match=message) as err:
        read(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_movie_toml(tmp_path):
    p = tmp_path / "movie.toml"
    p.write_text('fps = 4000\nonset_frame = 0\npulse_ms = 0\ncameras = ["a", "b"]\n'
                 'notes = "x"\n')
    info = read_movie_toml(p)
    assert (info.fps, info.onset_frame, info.pulse_ms, info.cameras) == (4000.0, 0, 0.0,
                                                                         ("a", "b"))
    p.write_text("onset_frame = -12\n")  # a camera frame number: before a .cine's trigger
    assert read_movie_toml(p).onset_frame == -12


@pytest.mark.parametrize("text, message", [
    ("fpss = 4000\n", r"unknown key\(s\) fpss \(known: fps, onset_frame, pulse_ms, cameras, "
                      r"notes\)"),
    ("fps = nan\n", "fps must be a finite number, got nan"),
    ("fps = inf\n", "fps must be a finite number, got inf"),
    ("fps = 0\n", "fps must be positive, got 0"),
    ("fps = -5\n", "fps must be positive, got -5"),
    ("onset_frame = -1.5\n", "onset_frame must be an integer, got -1.5"),
    ("onset_frame = inf\n", "onset_frame must be a finite number, got inf"),
    ("onset_frame = nan\n", "onset_frame must be a finite number, got nan"),
    ("onset_frame = 2.5\n", "onset_frame must be an integer, got 2.5"),
    ("pulse_ms = -inf\n", "pulse_ms must be a finite number"),
    ("fps = true\n", "fps must be a number"),
    ("cameras = \"xy\"\n", "cameras must be a list of names"),
])
def test_bad_movie_toml(tmp_path, text, message):
    _one_line_error(read_movie_toml, tmp_path / "movie.toml", text, message)
