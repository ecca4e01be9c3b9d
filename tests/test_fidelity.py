"""Fidelity metrics on planted contacts and foot travel with known answers."""

import numpy as np
import pytest

from tmt_dmc import characters
from tmt_dmc.templates import fidelity

PAIRS = fidelity.mirror_pairs(characters.QUADRUPED)  # (front L, R), (hind L, R)


def trot_schedule(cycles=4, steps=20, worlds=2):
  """(T, N, 4) reference contacts of a trot: each diagonal down for 12 of 20 steps."""
  phase = np.arange(cycles * steps) % steps
  first = phase < 12
  second = (phase >= 10) | (phase < 2)
  one = np.stack([first, second, second, first], -1)  # FL, FR, HL, HR
  return np.repeat(one[:, None], worlds, axis=1)


def still(reference):
  return np.zeros(reference.shape + (2,))


def test_a_perfect_copy_scores_full_agreement():
  reference = trot_schedule()
  got = fidelity.metrics(reference.copy(), reference, still(reference), 8, PAIRS)
  assert got["contact_iou"] == [1.0] * 4
  assert got["duty_error"] == [0.0] * 4
  assert got["stance_breaks"] == [0.0] * 4
  assert got["slip_cm"] == [0.0] * 4
  assert got["flight_error"] == 0.0
  assert got["asymmetry"] == dict.fromkeys(fidelity.ASYMMETRIC_METRICS, 0.0)
  assert all(fidelity.passes(fidelity.worst(got)).values())


def test_a_lift_and_retouch_inside_stance_is_one_break():
  reference = trot_schedule(cycles=4, worlds=2)
  contacts = reference.copy()
  contacts[34:36, 1, 2] = False  # hind left, world 1, in the middle of its stance
  counts = fidelity.stance_break_counts(contacts, reference)
  assert counts.tolist() == [0, 0, 1, 0]
  per_cycle = fidelity.stance_breaks(contacts, reference, cycles=8)
  assert per_cycle[2] == pytest.approx(1 / 8)
  # The IoU loses exactly the two steps; a normal swing is no break.
  stance = reference[:, :, 2].sum()
  assert fidelity.contact_iou(contacts, reference)[2] == pytest.approx((stance - 2) / stance)
  got = fidelity.metrics(contacts, reference, still(reference), 8, PAIRS)
  assert got["asymmetry"]["stance_breaks"] == pytest.approx(1 / 8, abs=1e-4)
  assert not fidelity.passes(fidelity.worst(got))["stance_breaks"]


def test_a_break_reports_how_high_the_foot_rose():
  reference = trot_schedule(cycles=4, worlds=2)
  contacts = reference.copy()
  contacts[34:36, 1, 2] = False  # one break of hind left, world 1
  heights = np.where(contacts, -0.002, 0.0)
  heights[34, 1, 2], heights[35, 1, 2] = 0.003, 0.004  # it rose 4 mm at most
  heights[10, 0, 2] = 0.05  # a normal swing's height is no break's
  lifts = fidelity.stance_break_lift_mm(contacts, reference, heights)
  assert lifts == [None, None, 4.0, None]
  got = fidelity.metrics(contacts, reference, still(reference), 8, PAIRS, heights=heights)
  assert got["break_lift_mm"] == lifts


def test_a_foot_that_unloads_in_the_ground_is_a_touch_gap_not_a_break():
  reference = trot_schedule(cycles=4, worlds=2)
  contacts = reference.copy()
  contacts[34:36, 1, 2] = False  # hind left, world 1: no touch, still 1 mm in the ground
  contacts[4, 0, 0] = False  # front left, world 0: no touch, and up 0.5 mm
  heights = np.where(contacts, -0.002, 0.0)
  heights[34:36, 1, 2] = -0.001
  heights[4, 0, 0] = 0.0005
  assert fidelity.stance_break_counts(contacts, reference).tolist() == [1, 0, 1, 0]
  assert fidelity.stance_break_counts(contacts, reference, heights).tolist() == [1, 0, 0, 0]
  got = fidelity.metrics(contacts, reference, still(reference), 8, PAIRS, heights=heights)
  assert got["stance_breaks"] == [pytest.approx(1 / 8, abs=1e-4), 0.0, 0.0, 0.0]
  assert got["touch_gaps"] == [
    pytest.approx(1 / 8, abs=1e-4),
    0.0,
    pytest.approx(1 / 8, abs=1e-4),
    0.0,
  ]
  assert got["break_lift_mm"] == [0.5, None, -1.0, None]


def test_a_gap_half_in_the_reference_stance_is_a_break():
  reference = trot_schedule(cycles=2, worlds=1)
  contacts = reference.copy()
  # Front left (stance steps 0..11) lifts at 10, is still up at 12 (the reference's
  # swing), retouches at 13, then swings: two of the gap's three steps in stance.
  contacts[10:13, 0, 0] = False
  contacts[13, 0, 0] = True
  # Front right is up at the first step, in its stance: the window cut that gap, no break.
  contacts[0, 0, 1] = False
  assert fidelity.stance_break_counts(contacts, reference).tolist() == [1, 0, 0, 0]


def test_a_gap_mostly_in_the_reference_swing_is_no_break():
  reference = trot_schedule(cycles=4, worlds=1)
  contacts = reference.copy()
  contacts[11, 0, 0] = False  # front left lifts one step early: its swing, longer
  assert fidelity.stance_break_counts(contacts, reference).tolist() == [0, 0, 0, 0]


def test_a_foot_sliding_3_cm_in_stance_reports_3_cm():
  reference = trot_schedule(cycles=2, worlds=1)
  moved = still(reference)
  # Front left's stances are steps 0..11 and 20..31: 11 held steps each, 3 cm in all.
  moved[1:12, 0, 0, 0] = 0.03 / 11
  moved[21:32, 0, 0, 1] = 0.03 / 11
  moved[12:21, 0, 0, 0] = 0.5  # in swing and on the touchdown step: not slip
  slip = fidelity.slip_cm(moved, reference)
  assert slip[0] == pytest.approx(3.0)
  assert slip[1:].tolist() == [0.0, 0.0, 0.0]
  got = fidelity.metrics(reference, reference, moved, 2, PAIRS)
  assert got["asymmetry"]["slip_cm"] == pytest.approx(3.0 / 1.5, abs=1e-4)
  assert not fidelity.passes(fidelity.worst(got))["slip_cm"]


def test_the_reference_own_asymmetry_is_not_counted():
  reference = trot_schedule(cycles=2, worlds=1)
  reference[10:12, 0, 0] = False  # a reference whose front left is down less
  reference[30:32, 0, 0] = False
  got = fidelity.metrics(reference.copy(), reference, still(reference), 2, PAIRS)
  assert got["asymmetry"]["duty"] == 0.0
  assert fidelity.asymmetry([0.5, 0.6, 0.6, 0.6], PAIRS, reference=[0.4, 0.6, 0.6, 0.6]) == (
    pytest.approx(0.1)
  )


def test_mirrored_feet_that_differ_show_as_asymmetry():
  reference = trot_schedule(cycles=2, worlds=1)
  contacts = reference.copy()
  contacts[12:14, 0, 0] = True  # front left stays down two steps longer each cycle
  contacts[32:34, 0, 0] = True
  got = fidelity.metrics(contacts, reference, still(reference), 2, PAIRS)
  extra = 4 / 40
  assert got["duty_error"][0] == pytest.approx(extra, abs=1e-4)
  assert got["asymmetry"]["duty"] == pytest.approx(extra, abs=1e-4)
  # The right foot's own match is untouched: the difference is all left-right.
  assert got["contact_iou"][1] == 1.0
  assert got["asymmetry"]["contact_iou"] == pytest.approx(1 - 24 / 28, abs=1e-4)


def test_flight_against_the_reference():
  reference = trot_schedule(cycles=1, worlds=1)
  contacts = reference.copy()
  contacts[10:12] = False  # every foot up for two steps
  assert fidelity.flight(contacts) == pytest.approx(2 / 20)
  assert fidelity.flight(reference) == 0.0


def about_y(angle):
  cos, sin = np.cos(angle), np.sin(angle)
  return np.array([[cos, 0.0, sin], [0.0, 1.0, 0.0], [-sin, 0.0, cos]])[None, None]


def test_contact_point_travel_of_a_rolling_foot_is_not_slip():
  poses = fidelity.FootPoses.__new__(fidelity.FootPoses)
  poses.radius = 0.02
  tilt, angle = 0.5, 0.1
  before = (np.zeros((1, 1, 3)), about_y(tilt))
  # Rolling forward without slipping: the centre moves r * angle, turning by angle.
  after = (np.array([[[0.02 * angle, 0.0, 0.0]]]), about_y(tilt + angle))
  travel = poses.contact_point_motion(before, after)
  assert np.linalg.norm(travel) < 0.02 * angle**2
  # Sliding without turning: the contact point moves with the centre.
  slid = (np.array([[[0.01, 0.0, 0.0]]]), about_y(tilt))
  assert poses.contact_point_motion(before, slid)[0, 0] == pytest.approx([0.01, 0.0])


def test_bars_and_directives():
  figures = {
    "contact_iou": 0.85,
    "duty_error": 0.06,
    "flight_error": 0.0,
    "stance_breaks": 0.05,
    "slip_cm": 1.6,
    "asymmetry": 0.01,
  }
  assert fidelity.passes(figures) == {
    "contact_iou": True,
    "duty_error": False,
    "flight_error": True,
    "stance_breaks": True,
    "slip_cm": False,
    "asymmetry": True,
  }
  worse = dict(figures, contact_iou=0.5, slip_cm=0.1)
  assert fidelity.worst_over([figures, worse])["contact_iou"] == 0.5
  assert fidelity.worst_over([figures, worse])["slip_cm"] == 1.6
  from tmt_dmc import motions

  assert [name for name, _ in fidelity.directives(motions.get("trot"))] == [
    "low",
    "nominal",
    "high",
  ]
  assert fidelity.directives(motions.get("stand")) == (("nominal", 0.0),)


def test_the_summary_marks_missed_bars():
  good = dict.fromkeys(fidelity.BARS, 0.0) | {"contact_iou": 1.0}
  bad = dict(good, slip_cm=2.0)
  result = {
    "directives": [{"name": "nominal", "speed": 1.0, "worst": good}],
    "worst_over_range": {"worst": good},
  }
  ranged = {
    "directives": [
      {"name": "low", "speed": 0.75, "worst": bad},
      {"name": "nominal", "speed": 1.0, "worst": good},
    ],
    "worst_over_range": {"worst": bad},
  }
  table = fidelity.summary_markdown({"stand": result, "trot": ranged}).splitlines()
  assert len(table) == 5 and "✗" not in table[2] and "✗" not in table[3]
  assert "| 2 ✗ |" in table[4] and "worst of 0.75, 1 m/s" in table[4]


def test_measure_runs_the_batched_engine():
  from tmt_dmc.templates import controller

  result = fidelity.measure(controller.load("trot"), worlds=2, seconds=0.5, warmup=0.25)
  assert [row["name"] for row in result["directives"]] == ["low", "nominal", "high"]
  nominal = result["directives"][1]
  assert nominal["alive_rate"] == 1.0 and len(nominal["metrics"]["contact_iou"]) == 4
  assert 0.0 < min(nominal["metrics"]["duty"]) and max(nominal["metrics"]["slip_cm"]) < 5.0
  assert set(result["worst_over_range"]["passes"]) == set(fidelity.BARS)
  with pytest.raises(ValueError, match="worlds >= 1"):
    fidelity.measure(controller.load("trot"), worlds=0)


def test_a_foot_a_step_late_reads_as_a_lag_not_a_bad_stance():
  """The forefeet landing and lifting 2 steps (50 ms) late lose a third of their IoU; at
  the lag they agree fully, and the hind feet, on time, read no lag."""
  reference = trot_schedule(cycles=4, worlds=2)
  contacts = reference.copy()
  contacts[:, :, :2] = np.roll(reference[:, :, :2], 2, axis=0)
  got = fidelity.metrics(contacts, reference, still(reference), 8, PAIRS, timestep=0.025)
  assert got["contact_iou"][0] == round(10 / 14, 4)
  assert got["contact_lag_ms"] == [50.0, 50.0, 0.0, 0.0]
  assert got["contact_iou_at_lag"] == [1.0] * 4
  early = np.roll(reference, -1, axis=0)
  lag, iou = fidelity.contact_lag(early, reference)
  assert lag.tolist() == [-1] * 4 and iou.tolist() == [1.0] * 4
  # A stance too long at both ends reads no lag: no shift mends it (over 20 cycles, where
  # the window's ends move the IoU by less than the tolerance).
  reference = trot_schedule(cycles=20, worlds=2)
  longer = reference | np.roll(reference, 1, axis=0) | np.roll(reference, -1, axis=0)
  lag, iou = fidelity.contact_lag(longer, reference)
  assert lag.tolist() == [0] * 4 and np.all(iou < 0.9)
  with pytest.raises(ValueError, match="max_steps must be in"):
    fidelity.contact_lag(reference[:6], reference[:6], max_steps=3)
