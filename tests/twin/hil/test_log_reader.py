"""The frame-log reader behind ``twin can-decode``: it reads what python-can reads, counts every unreadable
line or BLF block by kind and keeps decoding, and refuses a file with no frame at all in one line."""
import json
import random

import can
import pytest

from controllers.dbw.errors import HilConfigError
from controllers.dbw.frame_log import FrameLog
from twin.hil.logs import LINE_ERROR_KINDS, decode_log, decode_messages, load_csv, read_log

REPORT = can.Message(arbitration_id=0x065, data=bytes([0, 0, 0, 0, 0x6F, 0x0B, 0, 1]), is_extended_id=False)
"""A valid SteeringReport (29.27 m/s)."""

SAMPLE = [
    can.Message(timestamp=10.0, arbitration_id=0x65, data=bytes(range(8)), is_extended_id=False, channel=0),
    can.Message(timestamp=10.01, arbitration_id=0x1234567, data=b"\x01\x02", is_extended_id=True, is_rx=False,
                channel=0),
    can.Message(timestamp=10.02, arbitration_id=0x65, is_remote_frame=True, dlc=8, is_extended_id=False, channel=0),
    can.Message(timestamp=10.03, is_error_frame=True, channel=0),
    can.Message(timestamp=10.04, arbitration_id=0x123, is_fd=True, bitrate_switch=True, data=bytes(range(12)),
                is_extended_id=False, channel=0),
    can.Message(timestamp=10.05, arbitration_id=0x66, data=b"", is_extended_id=False, channel=0),
]
WRITER = {".log": can.CanutilsLogWriter, ".asc": can.ASCWriter, ".blf": can.BLFWriter}
READER = {".log": can.CanutilsLogReader, ".asc": can.ASCReader, ".blf": can.BLFReader}


def _key(m):
    return (round(m.timestamp, 6), m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, m.is_fd,
            m.bitrate_switch, m.dlc, bytes(m.data or b""), m.is_rx)


def _frame_log(path, n=5, t0=10.0):
    with FrameLog(path) as f:
        for i in range(n):
            f.write(REPORT, t0 + 0.02 * i, True)


def _bad(summary):
    return {k: v for k, v in summary["malformed"].items() if v}


@pytest.mark.parametrize("ext", [".log", ".asc", ".blf"])
def test_well_formed_logs_read_as_python_can_reads_them(tmp_path, ext):
    path = tmp_path / f"sample{ext}"
    w = WRITER[ext](str(path))
    for m in SAMPLE:
        w.on_message_received(m)
    w.stop()
    ref = READER[ext](str(path))
    expected = [_key(m) for m in ref]
    ref.stop()
    reader = read_log(path)
    assert [_key(m) for m in reader] == expected and len(expected) == len(SAMPLE)
    assert sum(reader.problems.values()) == 0


def test_malformed_candump_lines_are_counted_by_kind_and_decoding_goes_on(tmp_path):
    log = tmp_path / "damaged.log"
    _frame_log(log, n=3)
    good = log.read_text()
    log.write_text(good + "garbage\n"
                          "(10.1) can0 06A#ZZZZ\n"
                          "(10.1) can0 065#000\n"
                          "(ten) can0 065#0000000000000000\n"
                          "\n"
                          "(10.2) can0 065#000000006F0B0001 R\n"
                          "(10.3) can0 065#0000000")                # the writer was cut mid-token
    summary = decode_log(log, tmp_path / "out", plots=False)
    assert summary["frames"] == 4 and summary["messages"] == {"SteeringReport": 4}
    assert _bad(summary) == {"unparsable_line": 1, "bad_hex": 2, "bad_timestamp": 1, "truncated_line": 1}
    assert summary["malformed_total"] == 5 and summary["lines"] == 9        # blank lines not counted
    assert set(LINE_ERROR_KINDS) <= set(summary["malformed"]) and summary["malformed"]["dlc"] == 0
    assert summary["examples"][0].startswith("line 4: unparsable_line")
    assert any(e.startswith("line 10: truncated_line") for e in summary["examples"])
    written = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert written["malformed"]["bad_hex"] == 2
    rep = load_csv(tmp_path / "out" / "SteeringReport.csv")
    assert len(rep["time_s"]) == 4 and rep["time_s"][-1] == pytest.approx(0.2)


def test_a_cut_last_line_that_still_parses_is_kept_and_checked(tmp_path):
    log = tmp_path / "cut.log"
    _frame_log(log, n=2)
    log.write_text(log.read_text() + "(10.5) can0 065#000000006F0B")   # 6 of its 8 bytes
    _, summary = decode_messages(read_log(log))
    assert summary["frames"] == 3 and summary["malformed"]["dlc"] == 1 and summary["malformed"]["truncated_line"] == 0


def test_asc_events_are_skipped_and_bad_lines_counted(tmp_path):
    asc = tmp_path / "damaged.asc"
    _frame_log(asc, n=2)
    lines = asc.read_text().splitlines()
    end = lines.index("End TriggerBlock")
    lines[end:end] = [
        " 0.050000 1  Statistic: D 0 R 0 XD 0 XR 0 E 0 O 0 B 0.00%",
        " 0.060000 CAN 1 Status:chip status error active",
        "// a comment",
        "this is not an event",
        " 0.070000 1  65              Rx   d 8 00 00 00 00 6F 0B 00 QQ",
        " 0.080000 1  65              Rx   d 8 00 00 00 00",
        " 0.0.9 1  65              Rx   d 8 00 00 00 00 6F 0B 00 01",
        " 0.100000 1  65              Rx   d 8 00 00 00 00 6F 0B 00 01 Length = 228000 BitCount = 117",
    ]
    asc.write_text("\n".join(lines) + "\n")
    _, summary = decode_messages(read_log(asc))
    assert summary["frames"] == 3 and summary["messages"] == {"SteeringReport": 3}
    assert _bad(summary) == {"unparsable_line": 1, "bad_hex": 1, "missing_data": 1, "bad_timestamp": 1}


def test_asc_base_dec_is_honoured(tmp_path):
    asc = tmp_path / "dec.asc"
    asc.write_text("date Mon Jan 1 00:00:00.000 2024\nbase dec  timestamps absolute\nno internal events logged\n"
                   "Begin Triggerblock Mon Jan 1 00:00:00.000 2024\n"
                   " 0.0 1  101             Rx   d 8 0 0 0 0 111 11 0 1\n"
                   " 0.1 1  101             Rx   d 8 0 0 0 0 111 11 0 1FF\n"
                   "End TriggerBlock\n")
    frames = read_log(asc)
    got = list(frames)
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(0x65, bytes([0, 0, 0, 0, 0x6F, 0x0B, 0, 1]))]
    assert frames.problems["bad_hex"] == 1


def _random_bytes(n, seed=0):
    return random.Random(seed).randbytes(n)


@pytest.mark.parametrize("name, content, found", [
    ("noise.log", _random_bytes(4000), r"no CAN frame in \d+ lines \(\d+ unparsable"),
    ("noise.asc", _random_bytes(4000, 1), r"no CAN frame in \d+ lines \(\d+ unparsable"),
    ("garbage.asc", b"this is not a log\n" * 12, r"no CAN frame in 12 lines \(12 unparsable\)$"),
    ("empty.log", b"", r"empty file, no CAN frame$"),
    ("header.asc", b"date Mon Jan 1 00:00:00.000 2024\nbase hex  timestamps absolute\n",
     r"no CAN frame in 2 lines \(2 header or event lines\)$"),
    ("noise.blf", _random_bytes(4000, 2), r"no CAN frame: not a BLF file \(4000 bytes, no 'LOGG' file header\)$"),
    ("tiny.blf", b"LOG", r"no CAN frame: not a BLF file \(3 bytes"),
])
def test_a_log_without_any_frame_is_one_clear_config_error(tmp_path, name, content, found):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(HilConfigError, match=rf"^LOG '.*{name}': {found}"):
        decode_log(path, tmp_path / "out")
    assert not (tmp_path / "out").exists() and sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_a_blf_whose_only_frames_are_past_a_broken_header_is_a_config_error(tmp_path):
    blf = tmp_path / "cut.blf"
    _frame_log(blf, n=50)
    blf.write_bytes(blf.read_bytes()[:200])                  # the header and the start of the container
    with pytest.raises(HilConfigError, match=r"no CAN frame: BLF data unreadable after byte 200 of 200"):
        decode_log(blf, tmp_path / "out")


def _blf(path, n, container=2048):
    rng = random.Random(7)
    msgs = [can.Message(timestamp=100.0 + 0.01 * i, arbitration_id=rng.choice([0x60, 0x62, 0x64]),
                        data=rng.randbytes(8), is_extended_id=False, channel=0) for i in range(n)]
    w = can.BLFWriter(str(path), max_container_size=container)
    for m in msgs:
        w.on_message_received(m)
    w.stop()
    return [_key(m) for m in can.BLFReader(str(path))]


def test_a_blf_with_a_corrupt_tail_keeps_the_frames_before_it_and_counts_the_rest(tmp_path):
    blf = tmp_path / "tail.blf"
    original = _blf(blf, 300)
    data = bytearray(blf.read_bytes())
    for i in range(len(data) - 40, len(data)):
        data[i] ^= 0xA5
    blf.write_bytes(bytes(data))
    reader = read_log(blf)
    got = [_key(m) for m in reader]
    assert 200 < len(got) < 300 and got == original[:len(got)]        # earlier containers, bit-exact
    assert reader.problems["corrupt_data"] == 300 - len(got)
    assert sum(reader.problems.values()) == reader.problems["corrupt_data"]
    assert "unreadable BLF data" in reader.examples[0] and "of the 300 announced not read" in reader.examples[0]


def test_a_blf_cut_short_keeps_its_first_frames(tmp_path):
    blf = tmp_path / "cut.blf"
    original = _blf(blf, 300)
    blf.write_bytes(blf.read_bytes()[: blf.stat().st_size * 2 // 3])
    _, summary = decode_messages(read_log(blf))
    got = summary["frames"]
    assert 100 < got < 300 and summary["malformed"]["corrupt_data"] == 300 - got
    reader = read_log(blf)
    assert [_key(m) for m in reader] == original[:got]


def test_a_blf_with_one_damaged_container_says_its_frames_are_suspect(tmp_path):
    blf = tmp_path / "one.blf"
    _frame_log(blf, n=200)                                    # FrameLog: one compressed container
    data = bytearray(blf.read_bytes())
    data[-10] ^= 0x01                                         # zlib's checksum no longer matches
    blf.write_bytes(bytes(data))
    _, summary = decode_messages(read_log(blf))
    assert summary["frames"] > 0 and summary["malformed"]["corrupt_data"] >= 1
    assert summary["suspect_frames"] == summary["frames"]
    assert "may hold wrong bytes" in summary["examples"][0]


def test_read_log_refuses_a_missing_file_a_folder_and_an_unknown_extension(tmp_path):
    with pytest.raises(HilConfigError, match="no such file"):
        read_log(tmp_path / "none.log")
    (tmp_path / "d.log").mkdir()
    with pytest.raises(HilConfigError, match="is a folder"):
        read_log(tmp_path / "d.log")
    (tmp_path / "x.txt").write_text("(1.0) can0 065#00\n")
    with pytest.raises(HilConfigError, match=r"unknown log format '\.txt'; allowed: \.log, \.asc, \.blf"):
        read_log(tmp_path / "x.txt")


def test_can_decode_on_a_garbage_log_exits_2_with_one_line(tmp_path):
    from click.testing import CliRunner

    from twin.cli import main
    path = tmp_path / "garbage.asc"
    path.write_text("this is not a log\n" * 12)
    res = CliRunner().invoke(main, ["can-decode", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and "no CAN frame in 12 lines (12 unparsable)" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "out").exists()
