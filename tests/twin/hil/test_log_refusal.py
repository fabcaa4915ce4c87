"""``twin hil --log FILE`` refuses to overwrite a file that is not a frame log (issue 22 leftover)."""
from click.testing import CliRunner

from controllers.dbw.frame_log import FrameLog, looks_like_frame_log
from twin.cli import main


def test_frame_logs_are_told_from_other_files(tmp_path):
    import can
    for ext in (".log", ".asc", ".blf"):
        p = tmp_path / f"ours{ext}"
        log = FrameLog(p)
        log.write(can.Message(arbitration_id=0x60, data=bytes(8)), 0.5, is_rx=False)
        log.close()
        assert looks_like_frame_log(p), ext
    (tmp_path / "empty.log").write_bytes(b"")
    assert looks_like_frame_log(tmp_path / "empty.log")
    for ext, text in ((".log", "my notes\n"), (".asc", "hello\n"), (".blf", "not blf")):
        (tmp_path / f"notes{ext}").write_text(text)
        assert not looks_like_frame_log(tmp_path / f"notes{ext}"), ext


def test_hil_refuses_to_overwrite_an_unrelated_file(tmp_path):
    notes = tmp_path / "notes.log"
    notes.write_text("important notes, not a frame log\n")
    res = CliRunner().invoke(main, ["hil", "--mode", "mirror", "--can-interface", "virtual", "--out", str(tmp_path / "o"),
                                    "--log", str(notes)])
    assert res.exit_code == 2 and "--log" in res.output and "not a frame log" in res.output, res.output
    assert notes.read_text() == "important notes, not a frame log\n" and not (tmp_path / "o").exists()
