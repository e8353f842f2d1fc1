"""The record behind DATA_DIR/.source: the text the Makefile's shell pipeline wrote before, byte for byte."""

from __future__ import annotations

import os

from replication.processing import signature


def test_the_signature_names_the_source_its_csv_files_in_byte_order_and_the_missing_outputs(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name, text in (("b.csv", "22"), ("B.csv", "1"), ("_x.csv", "333"), ("notes.txt", "x")):
        (src / name).write_text(text)
        os.utime(src / name, ns=(1_797_521_621_640_965_595, 1_797_521_621_640_965_595))
    (src / "link.csv").symlink_to(src / "b.csv")         # a link counts as its target
    data = tmp_path / "data"
    data.mkdir()
    for name in signature.OUTPUTS[:-2]:
        (data / name).write_text("")
    text = signature.signature(src, data, "--format auto ")
    assert text.split("\n") == [
        f"source {os.path.realpath(src)}", "settings --format auto ",
        "file B.csv 1 1797521621.6409655950", "file _x.csv 3 1797521621.6409655950",
        "file b.csv 2 1797521621.6409655950", "file link.csv 2 1797521621.6409655950",
        "missing events.csv", "missing data_report.json"]


def test_an_absent_source_is_named_as_given(tmp_path):
    text = signature.signature(tmp_path / "nowhere", tmp_path, "--format citysim ")
    assert text.split("\n")[:2] == [f"source {tmp_path / 'nowhere'} (absent)", "settings --format citysim "]
    assert sum(line.startswith("missing ") for line in text.split("\n")) == len(signature.OUTPUTS)
