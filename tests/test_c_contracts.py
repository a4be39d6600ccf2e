"""The C runtime's documented contract, driven by random valid and invalid inputs: a refused
input leaves the whole state byte-identical (the struct's bytes compared before and after), but
for the one fault counter a function's contract names. Every public function with state is
covered: nav_ukf_init/predict/update/entropy, nav_policy_init/check/lookup, nav_runtime_init/
step, nav_steer, nav_node_init/rx/tick, nav_e2e_tx_init/protect/rx_init/check, nav_cia402_init/rx/
tick (and tests/test_cia402.py for the CiA 402 master's frame refusals). They run on the
pip-built runtime, the fixture policy bound at run time."""

import math
import shutil
import weakref
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from blurnav.protocol.codec import e2e_crc
from blurnav.runtime_py.c_core import CPolicyData, c_module
from blurnav.runtime_py.c_core import runtime_params as _runtime_params
from blurnav.runtime_py.can_node import cia402_params
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.trainer.config import load_config, load_drives

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
FIXTURE = Path(__file__).resolve().parent / "data" / "clusters_fixture.json"
CFG = load_config()
SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

# a real number, or one the runtime must refuse
REALS = st.one_of(
    st.floats(-0.2, 0.2),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e30, -5.0, 2.0]),
)


@pytest.fixture(scope="module")
def m():
    return c_module(True)


@cache
def _policy_data(m) -> CPolicyData:
    return CPolicyData(m, ClusterPolicy.load(FIXTURE))


def runtime_params(m, cfg):
    return _runtime_params(m, cfg, _policy_data(m))


def _bytes(m, obj) -> bytes:
    return bytes(m.ffi.buffer(obj))


def _without(m, obj, ctype: str, fields) -> bytes:
    """The struct's bytes with the named uint32 counters zeroed (a copy)."""
    raw = bytearray(_bytes(m, obj))
    for f in fields:
        off = m.ffi.offsetof(ctype, *f.split("."))
        raw[off : off + 4] = bytes(4)
    return bytes(raw)


def _runtime(m):
    ffi, lib = m.ffi, m.lib
    rt = ffi.new("nav_runtime_t *")
    P0 = np.diag([2.5e-3, 2.5e-3, 1.2e-3]).ravel().tolist()
    wps = ffi.new("double[][2]", [[9.0, 0.0]])
    rooms = ffi.NULL  # the fixture policy reads eq. 9's h
    assert lib.nav_runtime_init(rt, runtime_params(m, CFG), wps, rooms, 1, [1.0, 0.0, 0.0], P0) == 0
    return rt


UKF_COUNTERS = ("ukf.rejected_nonfinite", "ukf.rejected_range")


@SETTINGS
@given(dl=REALS, dr=REALS, obs=st.lists(st.tuples(REALS, REALS, REALS, REALS), max_size=9))
def test_runtime_step_refusals_change_nothing_but_their_counter(m, dl, dr, obs):
    ffi, lib = m.ffi, m.lib
    rt = _runtime(m)
    for _ in range(3):  # a few good ticks first, so the state is not the initial one
        lib.nav_runtime_step(rt, 0.05, 0.05, ffi.NULL, 0, ffi.new("nav_wheel_cmd_t *"))
    cmd = ffi.new("nav_wheel_cmd_t *")
    o = ffi.new("nav_obs_t[]", obs or 1)
    before, cmd_before = _without(m, rt, "nav_runtime_t", UKF_COUNTERS), _bytes(m, cmd)
    counts = (rt.ukf.rejected_nonfinite, rt.ukf.rejected_range)
    status = lib.nav_runtime_step(rt, dl, dr, o, len(obs), cmd)
    if status in (lib.NAV_E_NONFINITE, lib.NAV_E_RANGE):
        assert _without(m, rt, "nav_runtime_t", UKF_COUNTERS) == before
        assert _bytes(m, cmd) == cmd_before
        grew = (rt.ukf.rejected_nonfinite - counts[0], rt.ukf.rejected_range - counts[1])
        assert grew == ((1, 0) if status == lib.NAV_E_NONFINITE else (0, 1))
    else:
        assert status == lib.NAV_OK, status
        vals = [dl, dr] + [v for t in obs for v in t]
        assert all(math.isfinite(v) for v in vals)


@SETTINGS
@given(
    x0=st.lists(REALS, min_size=3, max_size=3),
    diag=st.lists(st.sampled_from([1e-3, 0.0, -1e-3, math.nan, 1e-6]), min_size=3, max_size=3),
    alpha=st.sampled_from([1.0, 0.0, -1.0, math.nan]),
    n_wp=st.integers(0, 10),
)
def test_refused_inits_leave_the_state_as_it_was(m, x0, diag, alpha, n_wp):
    ffi, lib = m.ffi, m.lib
    rt = _runtime(m)
    for _ in range(3):
        lib.nav_runtime_step(rt, 0.05, 0.04, ffi.NULL, 0, ffi.new("nav_wheel_cmd_t *"))
    p = runtime_params(m, CFG)
    p.ukf.alpha = alpha
    wps = ffi.new("double[][2]", [[float(i), 0.0] for i in range(max(n_wp, 1))])
    P0 = np.diag(diag).ravel().tolist()
    before = _bytes(m, rt)
    status = lib.nav_runtime_init(rt, p, wps, ffi.NULL, n_wp, x0, P0)
    if status != lib.NAV_OK:
        assert _bytes(m, rt) == before, lib.nav_status_name(status)
    u = ffi.new("nav_ukf_t *")  # the filter alone, through its own init
    good = runtime_params(m, CFG)
    assert lib.nav_ukf_init(u, ffi.addressof(good.ukf), [0, 0, 0], np.eye(3).ravel().tolist()) == 0
    before = _bytes(m, u)
    if lib.nav_ukf_init(u, ffi.addressof(p.ukf), x0, P0) != lib.NAV_OK:
        assert _bytes(m, u) == before


def test_entropy_steer_and_null_arguments_change_nothing(m):
    ffi, lib = m.ffi, m.lib
    rt = _runtime(m)
    before = _bytes(m, rt)
    h = ffi.new("double *", 7.0)
    assert lib.nav_ukf_entropy(ffi.NULL, h) == lib.NAV_E_ARG and h[0] == 7.0
    assert lib.nav_ukf_entropy(ffi.addressof(rt.ukf), ffi.NULL) == lib.NAV_E_ARG
    cmd = ffi.new("nav_wheel_cmd_t *", (1.0, 2.0, 3.0, 4.0))
    cp = ffi.addressof(runtime_params(m, CFG).controller)
    for phi, d, v in ((math.nan, 1.0, 0.5), (0.1, math.inf, 0.5), (0.1, 1.0, -0.5)):
        assert lib.nav_steer(cp, phi, d, v, 0, cmd) != lib.NAV_OK
        assert (cmd.v, cmd.omega, cmd.v_left, cmd.v_right) == (1.0, 2.0, 3.0, 4.0)
    assert lib.nav_runtime_step(rt, 0.0, 0.0, ffi.NULL, 3, cmd) == lib.NAV_E_ARG
    assert lib.nav_runtime_step(rt, 0.0, 0.0, ffi.NULL, 0, ffi.NULL) == lib.NAV_E_ARG
    assert _bytes(m, rt) == before


def _keep(*_):
    pass


def _node(m, cia402=False):
    ffi, lib = m.ffi, m.lib
    p = ffi.new("nav_node_params_t *")
    p.runtime = runtime_params(m, CFG)[0]
    p.P0 = np.diag([2.5e-3, 2.5e-3, 1.2e-3]).ravel().tolist()
    p.max_delta_counter, p.feedback_timeout_ticks, p.feedback_recover_ticks = 3, 3, 2
    if cia402:
        p.motor_profile = lib.NAV_MOTOR_CIA402
        cia = cia402_params(m, load_drives())
        p.cia402 = cia[0]
        weakref.finalize(p, _keep, cia)  # its commissioning table lives while p does
    n = ffi.new("nav_node_t *")
    assert lib.nav_node_init(n, p) == lib.NAV_OK
    return n, p


@SETTINGS
@given(
    field=st.sampled_from(
        ["max_delta_counter", "feedback_timeout_ticks", "feedback_recover_ticks", "motor_profile",
         "cia402.node_id", "cia402.controller_id", "cia402.counts_per_m", "cia402.polarity"]
    ),
    value=st.sampled_from([0, 15, 200, -1, 2]),
    cia402=st.booleans(),
)  # fmt: skip
def test_node_init_refuses_any_bad_field_changing_nothing(m, field, value, cia402):
    ffi, lib = m.ffi, m.lib
    n, p = _node(m, cia402)
    lib.nav_node_tick(n, ffi.new("nav_can_frame_t[]", lib.NAV_NODE_MAX_TX), ffi.new("uint32_t *"))
    if field == "cia402.node_id":
        p.motor_profile, p.cia402.node_id = lib.NAV_MOTOR_CIA402, [value % 256, 4]
    elif field == "cia402.controller_id":
        p.motor_profile, p.cia402.controller_id = lib.NAV_MOTOR_CIA402, value % 256
    elif field == "cia402.counts_per_m":
        p.motor_profile, p.cia402.counts_per_m = lib.NAV_MOTOR_CIA402, float(value) * -1.0
    elif field == "cia402.polarity":
        bad = {0: 0, 15: 15, 200: -100, -1: 0, 2: 2}[value]  # anything but +-1, as int8_t
        p.motor_profile, p.cia402.polarity = lib.NAV_MOTOR_CIA402, [1, bad]
    else:
        setattr(p, field, value % (2**8 if field == "max_delta_counter" else 2**32))
    before = _bytes(m, n)
    if lib.nav_node_init(n, p) != lib.NAV_OK:
        assert _bytes(m, n) == before
    else:  # accepted: then it was in range
        assert p.max_delta_counter in range(1, 15) and p.motor_profile in (0, 1)


def test_node_rx_and_tick_refuse_null_and_long_frames_counting_only(m):
    ffi, lib = m.ffi, m.lib
    for cia402 in (False, True):
        n, _ = _node(m, cia402)
        before = _bytes(m, n)
        assert lib.nav_node_rx(n, ffi.NULL) == lib.NAV_E_ARG
        assert lib.nav_node_rx(ffi.NULL, ffi.new("nav_can_frame_t *")) == lib.NAV_E_ARG
        assert lib.nav_node_tick(n, ffi.NULL, ffi.new("uint32_t *")) == lib.NAV_E_ARG
        assert lib.nav_node_tick(n, ffi.new("nav_can_frame_t[8]"), ffi.NULL) == lib.NAV_E_ARG
        assert _bytes(m, n) == before
        f = ffi.new("nav_can_frame_t *", {"id": 0x80, "len": 9})
        fields = ("counters.rx_frames", "counters.wrong_length")
        state = _without(m, n, "nav_node_t", fields)
        assert lib.nav_node_rx(n, f) == lib.NAV_E_RANGE
        assert _without(m, n, "nav_node_t", fields) == state
        assert (n.counters.rx_frames, n.counters.wrong_length) == (1, 1)


@SETTINGS
@given(
    frame=st.binary(min_size=0, max_size=8),
    max_delta=st.integers(0, 20),
    protect=st.booleans(),
)
def test_e2e_refusals_change_only_their_counter(m, frame, max_delta, protect):
    ffi, lib = m.ffi, m.lib
    if protect and len(frame) == 8:  # half the 8-byte frames carry their CRC: some are used
        frame = bytes([e2e_crc(0x101, frame)]) + frame[1:]
    rx = ffi.new("nav_e2e_rx_t *")
    assert lib.nav_e2e_rx_init(rx, 3) == lib.NAV_OK
    before = _bytes(m, rx)
    if lib.nav_e2e_rx_init(rx, max_delta) != lib.NAV_OK:
        assert _bytes(m, rx) == before and not 1 <= max_delta <= 14
    tx = ffi.new("nav_e2e_tx_t *")
    assert lib.nav_e2e_tx_init(tx) == lib.NAV_OK
    assert lib.nav_e2e_protect(tx, 0x101, ffi.NULL) == lib.NAV_E_ARG and tx.counter == 0
    lib.nav_e2e_rx_init(rx, 3)
    result = ffi.new("nav_e2e_result_t *")
    counters = ("ok", "wrong_length", "bad_crc", "repeated", "wrong_seq")
    state = _without(m, rx, "nav_e2e_rx_t", counters)
    buf = ffi.new("uint8_t[8]", frame.ljust(8, b"\0"))
    lib.nav_e2e_check(rx, 0x101, buf, len(frame), result)
    # the outcome, from the frame alone (the receiver is fresh: any counter is in sequence)
    if len(frame) != 8:
        expected = lib.NAV_E2E_WRONG_LENGTH
    elif e2e_crc(0x101, frame) != frame[0]:
        expected = lib.NAV_E2E_BAD_CRC
    else:
        expected = lib.NAV_E2E_OK
    assert result[0] == expected
    if expected != lib.NAV_E2E_OK:
        assert _without(m, rx, "nav_e2e_rx_t", counters) == state
        assert rx.wrong_length + rx.bad_crc == 1 and rx.ok == 0
    else:
        assert (rx.ok, rx.synced, rx.last) == (1, 1, frame[1] & 0x0F)
        again = rx.ok
        lib.nav_e2e_check(rx, 0x101, buf, 8, result)  # the same frame again: a repeat
        assert result[0] == lib.NAV_E2E_REPEATED and rx.repeated == 1 and rx.ok == again


@SETTINGS
@given(
    field=st.sampled_from(
        [
            "version",
            "features",
            "count",
            "last_count",
            "means_len",
            "velocity_len",
            "crc32",
            "lo",
            "hi",
            "offset",
            "velocity",
            "value",
        ]  # fmt: skip
    ),
    value=st.integers(0, 2**32 - 1),
)
def test_policy_init_refuses_a_bad_descriptor_changing_nothing(m, field, value):
    """Each descriptor field set to a random value (a pointer field to NULL, or one data value
    changed): refused with its own status and *self byte-identical, or accepted only when the
    descriptor is still the good one."""
    ffi, lib = m.ffi, m.lib
    good = _policy_data(m)
    pol = ffi.new("nav_policy_t *")
    assert lib.nav_policy_init(pol, good.data) == lib.NAV_OK
    v = ffi.new("float *")
    assert lib.nav_policy_lookup(pol, math.nan, 0.0, -10.0, 1, v) == lib.NAV_E_NONFINITE
    d = ffi.new("nav_policy_data_t *", good.data[0])
    if field in ("lo", "hi", "offset", "velocity"):
        setattr(d, field, ffi.NULL)
    elif field == "value":  # one data word changed (a copy of the arrays: good stays good)
        means = ffi.new("float[]", list(good.data.means[0 : good.data.means_len]))
        means[value % good.data.means_len] += 1.0 + value % 7
        d.means = means
    else:
        setattr(d, field, value)
    before = _bytes(m, pol)
    status = lib.nav_policy_init(pol, d)
    assert lib.nav_policy_check(d) == status  # check and init agree, check binds nothing
    if status == lib.NAV_OK:
        assert bytes(ffi.buffer(d)) == bytes(ffi.buffer(good.data))
    else:
        assert _bytes(m, pol) == before
        expected = {
            "version": lib.NAV_E_VERSION,
            # the room flag alone is a sound descriptor of other data: its CRC fails
            "features": lib.NAV_E_CRC if value == lib.NAV_POLICY_F_ROOM else lib.NAV_E_RANGE,
            "count": lib.NAV_E_RANGE,
            "last_count": lib.NAV_E_RANGE,
            "means_len": lib.NAV_E_RANGE,
            "velocity_len": lib.NAV_E_RANGE,
            "crc32": lib.NAV_E_CRC,
            "lo": lib.NAV_E_ARG,
            "hi": lib.NAV_E_ARG,
            "offset": lib.NAV_E_ARG,
            "velocity": lib.NAV_E_ARG,
            "value": lib.NAV_E_CRC,
        }[field]
        assert status == expected
    bound = _bytes(m, pol)  # what the call above left (bound to d when d was still good)
    assert lib.nav_policy_init(ffi.NULL, good.data) == lib.NAV_E_ARG
    assert lib.nav_policy_init(pol, ffi.NULL) == lib.NAV_E_ARG and _bytes(m, pol) == bound
