"""Progress stages: an interrupted stage is not reported as done (the CLI's Ctrl-C prints one line only)."""

import io

import pytest

from tsdtm_drake import progress


def test_interrupted_stage_is_not_reported_done():
    buf = io.StringIO()
    rep = progress.Reporter(buf, live=False)
    with pytest.raises(KeyboardInterrupt), rep.stage("deployment", total=2.0) as st:
        st.update(1.0)
        raise KeyboardInterrupt
    assert buf.getvalue() == ""
    with rep.stage("deployment", total=1.0) as st:
        st.update(1.0)
    assert buf.getvalue().startswith("deployment: done in")


def test_interrupted_live_stage_ends_its_line():
    buf = io.StringIO()
    rep = progress.Reporter(buf, live=True, min_interval_s=0.0)
    with pytest.raises(RuntimeError), rep.stage("deployment", total=2.0) as st:
        st.update(1.0)
        raise RuntimeError("solver failed")
    assert buf.getvalue().endswith("\n") and "done" not in buf.getvalue()


def test_a_total_that_was_an_estimate_grows_with_what_is_done():
    """The deployment cycle's total is an estimate of the simulated time (202.1 s); the run went to 224.9 s. The line
    never shows more done than the total, and the final line is the real total."""
    buf = io.StringIO()
    rep = progress.Reporter(buf, live=True, min_interval_s=0.0)
    with rep.stage("deployment cycle", total=202.1, unit="s simulated") as st:
        st.update(150.0)
        assert "150/202.1 s simulated" in st.line() and "ETA" in st.line()
        st.update(224.9)
        assert st.total == 224.9 and "224.9/224.9 s simulated" in st.line()
    assert "224.9/202.1" not in buf.getvalue()


def test_a_paper_match_reads_as_one_line_not_a_repr():
    from tsdtm_drake.structure.studies import PaperMatch

    m = PaperMatch(variant="with-links", target_hz=0.57, f1_hz=0.62, f1_at_low_hz=0.3, f1_at_high_hz=0.7, low=1e2, high=1e8,
                   hinge_stiffness_Nm_per_rad=1.2e4, why="", youngs_modulus_factor=0.85, equivalent_youngs_modulus_GPa=290.0,
                   sqrt_factor_if_by_diameter=0.92)
    text = f"match with-links: {m}"
    assert "PaperMatch(" not in text and "\n" not in text
    assert "0.57 Hz" in text and "0.62 Hz" in text and "1.2e+04 N m/rad" in text


def test_note_steps_the_innermost_open_stage_and_grows_an_estimate():
    """Library code deep in a study calls progress.note: a step of the innermost open stage of the current reporter
    (its estimated total grows rather than being passed), or a message when no stage is open."""
    import io

    from tsdtm_drake import progress

    buf = io.StringIO()
    rep = progress.Reporter(buf, live=False)
    with progress.using(rep):
        progress.note("before any stage")
        with rep.stage("outer", total=5) as outer, rep.stage("inner", total=2) as inner:
            for k in range(3):
                progress.note(f"step {k}")
        assert (inner.done, inner.total, inner.note) == (3.0, 3.0, "step 2") and outer.done == 0.0
        assert rep.open_stages == []
    assert buf.getvalue().splitlines()[0] == "before any stage"
