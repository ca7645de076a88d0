"""Damaged inputs (truncated, zero-filled, bit-flipped) end in the project's own one-line error,
never another exception: camera files, movie.toml, settings, kinematics tables."""

from pathlib import Path

import cv2
import pandas as pd

from pipeline.analysis import analyze_file
from pipeline.config import read_config
from pipeline.errors import InputError
from pipeline.moviedir import read_movie_toml
from pipeline.movies import FrameWriter, open_camera

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"


def _read_all(path: Path) -> None:
    with open_camera(path) as r:
        for _ in r:
            pass


def test_video_files(tmp_path, rng, fuzz, fuzz_examples):
    good = tmp_path / "good.avi"
    with FrameWriter(good) as w:
        for _ in range(6):
            w.write(rng.integers(0, 255, (24, 32)).astype("uint8"))
    bad = tmp_path / "xy.avi"

    def body(blob):
        bad.write_bytes(blob)
        fuzz.check(lambda: _read_all(bad), InputError)

    fuzz.run(fuzz.corrupted(good.read_bytes()), body, fuzz_examples)


def test_image_frames(tmp_path, rng, fuzz, fuzz_examples):
    folder = tmp_path / "xy"
    folder.mkdir()
    for i in range(2):
        cv2.imwrite(str(folder / f"{i:06d}.png"), rng.integers(0, 255, (24, 32)).astype("uint8"))
    good = (folder / "000001.png").read_bytes()

    def body(blob):
        (folder / "000001.png").write_bytes(blob)
        fuzz.check(lambda: _read_all(folder), InputError)

    fuzz.run(fuzz.corrupted(good), body, fuzz_examples)


def test_cine_files(shared_data, tmp_path, fuzz, fuzz_examples):
    good = (shared_data / "cine" / "cine_781.cine").read_bytes()
    bad = tmp_path / "xy.cine"

    def body(blob):
        bad.write_bytes(blob)
        fuzz.check(lambda: _read_all(bad), InputError)

    fuzz.run(fuzz.corrupted(good), body, fuzz_examples)


def test_movie_toml_and_settings(tmp_path, fuzz, fuzz_examples):
    movie = (SAMPLE / "movie.toml").read_bytes()
    settings = b"[reconstruction]\nvoxel_mm = 0.05\nmax_gap_frames = 8\nlevels = 4\n"
    p = tmp_path / "x.toml"

    def body(pair):
        which, blob = pair
        p.write_bytes(blob)
        fuzz.check(lambda: (read_movie_toml if which else read_config)(p), InputError)

    from hypothesis import strategies as st

    fuzz.run(st.one_of(fuzz.corrupted(movie).map(lambda b: (True, b)),
                       fuzz.corrupted(settings).map(lambda b: (False, b))), body, fuzz_examples)


def test_kinematics_tables(tmp_path, fuzz, fuzz_examples):
    table = pd.read_csv(SAMPLE / "truth.csv").iloc[:160]
    good = table.to_csv(index=False, float_format="%.6g").encode()
    p = tmp_path / "kinematics.csv"

    def body(blob):
        p.write_bytes(blob)
        fuzz.check(lambda: analyze_file(p, tmp_path / "out", fps=8000.0, onset_frame=80),
                   InputError)

    fuzz.run(fuzz.corrupted(good), body, fuzz_examples)
