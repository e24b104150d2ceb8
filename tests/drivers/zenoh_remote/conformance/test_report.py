"""The report: each check's figures in its JSON, the table's limit column wide enough for every limit."""

from lfp_baxter.drivers.zenoh_remote.conformance import CHECKS, CheckResult, Settings, format_row, table_header
from lfp_baxter.drivers.zenoh_remote.conformance.report import LIMIT_WIDTH


def test_figures_go_into_the_json_and_the_detail_into_the_row():
    result = CheckResult("camera_latency", True, 0.0123, "s", "|lag| <= 0.2 s", "frames show the arm ...",
                         {"start_s": 0.01, "stop_s": 0.0123})
    assert result.to_dict()["figures"] == {"start_s": 0.01, "stop_s": 0.0123}
    row = format_row(result)
    assert row.split()[:3] == ["camera_latency", "PASS", "0.0123"] and row.endswith("frames show the arm ...")
    assert CheckResult("x", False, None, "s", "<= 1 s", "why").to_dict()["figures"] == {}


def test_every_limit_fits_its_column():
    widest = max(len(check.limit_text(Settings())) for check in CHECKS)
    assert widest <= LIMIT_WIDTH
    header, row = table_header(), format_row(CheckResult("trajectory_tracking", True, 1e-4, "rad",
                                                         CHECKS[0].limit_text(Settings()), "detail"))
    assert header.index("detail") == row.index("detail")  # the columns line up


def test_a_check_that_does_not_apply_reads_skip_with_its_reason():
    result = CheckResult("refuse_body_collision", True, None, "rad", "moved <= 0.005 rad",
                         "skipped: panda has no collision model", skipped=True)
    assert format_row(result).split()[:3] == ["refuse_body_collision", "SKIP", "-"]
    assert result.to_dict()["skipped"] is True
    assert CheckResult("x", False, None, "s", "<= 1 s", "why").verdict == "FAIL"
