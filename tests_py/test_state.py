"""FMU state: get/set/free, serialization, cross-process resume, hostile buffers, leaks.

Conformance items: STATE-01..STATE-11 (STATE-10 as a seeded fuzz loop of a few hundred
truncated / bit-flipped / random buffers; STATE-11 as 10^4 cycles with flat RSS).
Time grids use h = 2^-10 s where exact resumption through fmpy is compared, so that
t_k = k*h is exact in binary and every master computes the same communication points.
"""

from __future__ import annotations

import random
import struct
import zlib
from ctypes import byref, c_size_t, c_void_p

import numpy as np
import pytest

import fmpy
from fmi2capi import ERROR, OK, anon_bytes, check_one_status_line, fmi2Byte, status_lines
from mdinfo import in_range_value
from smmodel import H, I, IM, SC, T, build
from support import assert_bit_identical, forked, run_python

DT = 2.0 ** -10


def _vars(md):
    return [v for v in md.variables if v.type in ("Real", "Integer", "Boolean")]


def snapshot(inst, md) -> np.ndarray:
    """All variable values as one float64 vector (Integer/Boolean converted exactly)."""
    out = []
    for ty, g in (("Real", inst.get_real), ("Integer", inst.get_integer),
                  ("Boolean", inst.get_boolean)):
        vs = [v for v in md.variables if v.type == ty]
        if vs:
            s, x = g([v.vr for v in vs])
            assert s == OK, inst.log
            out.extend(float(a) for a in x)
    return np.array(out)


def drive(inst, md, n, schedule=None, h=H):
    """n steps from the instance's time; schedule {step index: [(var, value)]} applied before
    that step; returns the snapshots after every step (n x nvars)."""
    rows = []
    for k in range(n):
        for v, x in (schedule or {}).get(k, []):
            assert inst.set(v, x) in (OK, 1), inst.log
        assert inst.step(h) == OK, inst.log
        rows.append(snapshot(inst, md))
    return np.array(rows)


def _input_schedule(md, at=5, back_to_start=False):
    """Set every ranged Real input at step `at`: away from its start value, or back to it."""
    real_in = [v for v in md.inputs if v.type == "Real" and v.max is not None]
    return {at: [(v, v.start if back_to_start else in_range_value(v)) for v in real_in]}


# ---- STATE-01 / 03 / 05 ---------------------------------------------------------------------
@forked()
def test_restore_is_exact(dut):
    """STATE-05 / STATE-01: run to t1, get state, continue to t2 (with an input change after
    t1) recording every variable; set the state, repeat -> bit-identical. Inputs changed after
    t1 are restored too (the replay reads them before re-setting them)."""
    md = dut.md
    inst = build(dut, SC)
    drive(inst, md, 20, _input_schedule(md, at=3))
    t1 = inst.time
    s, st = inst.get_state()
    assert s == OK
    later = _input_schedule(md, at=10, back_to_start=True)
    first = drive(inst, md, 30, later)
    assert inst.set_state(st) == OK
    inst.time = t1
    assert inst.get_real([md.time.vr]) == (OK, [t1])
    second = drive(inst, md, 30, later)
    assert_bit_identical(first, second, "replay after SetFMUstate")
    assert inst.set_state(st) == OK   # STATE-03: a state can be set any number of times
    inst.time = t1
    third = drive(inst, md, 30, later)
    assert_bit_identical(first, third, "second replay")


@forked()
def test_state_is_an_independent_copy_and_portable_between_instances(dut):
    """STATE-03: later changes of the instance do not affect the state; the state can be set
    into another live instance (STATE-04: even a freshly instantiated one) and continues it
    exactly."""
    md = dut.md
    a = build(dut, SC, name="a")
    drive(a, md, 10)
    s, st = a.get_state()
    t1 = a.time
    ref = drive(a, md, 25, _input_schedule(md, at=2))
    b = dut.new("b")                     # Instantiated, never initialised
    assert b.set_state(st) == OK, b.log
    b.time = t1
    got = drive(b, md, 25, _input_schedule(md, at=2))
    assert_bit_identical(ref, got, "state set into a fresh instance")
    c = build(dut, SC, name="c")
    drive(c, md, 3)
    assert c.set_state(st) == OK
    c.time = t1
    assert_bit_identical(ref, drive(c, md, 25, _input_schedule(md, at=2)), "into a running one")


@forked()
@pytest.mark.parametrize("mode", [I, IM, SC, T])
def test_state_restores_mode_and_time(dut, mode):
    """STATE-04: SetFMUstate restores the mode stored in the state (into an instance in any
    other mode), and the time."""
    md = dut.md
    src = build(dut, mode, name="src")
    if mode == SC:
        drive(src, md, 7)
    s, st = src.get_state()
    assert s == OK
    dst = build(dut, T if mode != T else SC, name="dst")
    assert dst.set_state(st) == OK, dst.log
    if mode == I:
        assert dst.setup(0.0) == OK and dst.enter_init() == OK, dst.log
    elif mode == IM:
        assert dst.exit_init() == OK, dst.log
    elif mode == SC:
        assert dst.get_real([md.time.vr]) == (OK, [src.time])
        assert dst.do_step(src.time, H) == OK, dst.log
    else:
        assert dst.do_step(dst.time, H) == ERROR   # Terminated: DoStep illegal
        dst2 = build(dut, SC, name="dst2")
        assert dst2.set_state(st) == OK and dst2.terminate() == ERROR   # still Terminated


@forked()
def test_get_state_into_existing_state_overwrites_in_place(dut):
    """STATE-02: GetFMUstate with a live *s overwrites it and returns the same pointer."""
    md = dut.md
    inst = build(dut, SC)
    s, st = inst.get_state()
    addr = st.value
    drive(inst, md, 5)
    t2 = inst.time
    after = snapshot(inst, md)
    s, st2 = inst.get_state(st)
    assert s == OK and st2.value == addr
    drive(inst, md, 5)
    assert inst.set_state(st) == OK
    assert_bit_identical(snapshot(inst, md), after, "overwritten state")
    assert inst.get_real([md.time.vr]) == (OK, [t2])


@forked()
def test_free_state_semantics(dut):
    """STATE-06: FreeFMUstate(NULL) and (*s == NULL) are OK no-ops; a live state is freed and
    *s set to NULL; freeing it again is an illegal call."""
    inst = build(dut, SC)
    assert dut.lib.fmi2FreeFMUstate(inst.c, None) == OK
    null = c_void_p()
    assert inst.free_state(null) == OK and null.value is None
    s, st = inst.get_state()
    old = st.value
    assert inst.free_state(st) == OK
    assert st.value is None
    assert status_lines(inst.log) == []
    s = inst.free_state(c_void_p(old))
    assert s == ERROR
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2FreeFMUstate"])


# ---- STATE-07 / 08 ----------------------------------------------------------------------------
@forked()
def test_serialized_size_and_buffer_rules(dut):
    """STATE-07: size is exact; serializing into size >= n writes exactly n bytes; size < n
    or a NULL buffer is an illegal call that writes nothing."""
    inst = build(dut, SC)
    s, st = inst.get_state()
    n = c_size_t()
    assert dut.lib.fmi2SerializedFMUstateSize(inst.c, st, byref(n)) == OK
    n = n.value
    assert n > 0
    big = (fmi2Byte * (n + 64))(*([b"\xaa"] * (n + 64)))
    assert dut.lib.fmi2SerializeFMUstate(inst.c, st, big, n + 64) == OK
    raw = bytes(big)
    assert raw[n:] == b"\xaa" * 64, "wrote beyond the serialized size"
    s, exact = inst.serialize(st)
    assert s == OK and exact == raw[:n]
    small = (fmi2Byte * n)(*([b"\xaa"] * n))
    inst.clear_log()
    assert dut.lib.fmi2SerializeFMUstate(inst.c, st, small, n - 1) == ERROR
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2SerializeFMUstate"])
    assert bytes(small) == b"\xaa" * n, "an illegal serialize call wrote into the buffer"


@forked()
def test_serialized_format_is_self_describing(dut):
    """STATE-08: the buffer carries the GUID, ends with a little-endian CRC-32 of everything
    before it, contains no pointers (identical bytes for identical states of different
    instances, serialize twice -> same bytes)."""
    md = dut.md
    a = build(dut, SC, name="a")
    b = build(dut, SC, name="b")
    drive(a, md, 4)
    drive(b, md, 4)
    sa, sta = a.get_state()
    sb, stb = b.get_state()
    _, da = a.serialize(sta)
    _, da2 = a.serialize(sta)
    _, db = b.serialize(stb)
    assert da == da2
    assert da == db, "serialized states of equal instances differ (pointers or garbage inside?)"
    assert dut.guid.encode() in da, "the serialized state must carry the FMU GUID"
    crc = struct.unpack("<I", da[-4:])[0]
    assert crc == zlib.crc32(da[:-4]), "last 4 bytes are not the CRC-32 of the rest"


@forked()
def test_deserialize_into_fresh_instance_continues_exactly(dut):
    """STATE-04 / STATE-09: deserialize into a fresh instance (allocating, *s == NULL), set it,
    continue bit-identically; deserializing into a live *s reuses it."""
    md = dut.md
    a = build(dut, SC, name="a")
    drive(a, md, 12, _input_schedule(md, at=4))
    s, st = a.get_state()
    _, data = a.serialize(st)
    t1 = a.time
    ref = drive(a, md, 20)
    b = dut.new("b")
    s, stb = b.deserialize(data)
    assert s == OK and stb.value
    assert b.set_state(stb) == OK
    b.time = t1
    assert_bit_identical(ref, drive(b, md, 20), "deserialized continuation")
    s, st_other = b.get_state()
    addr = st_other.value
    s, st_again = b.deserialize(data, state=st_other)
    assert s == OK and st_again.value == addr, "a live *s must be reused"


@forked()
def test_deserialize_rejects_foreign_guid(dut):
    """STATE-09: a buffer with another GUID (checksum made consistent) is refused with a
    precise line; *s unchanged."""
    inst = build(dut, SC)
    s, st = inst.get_state()
    _, data = inst.serialize(st)
    g = dut.guid.encode()
    other = (g[:1] + (b"0" if g[1:2] != b"0" else b"1") + g[2:])
    forged = data[:-4].replace(g, other)
    assert forged != data[:-4]
    forged += struct.pack("<I", zlib.crc32(forged))
    keep = c_void_p(st.value)
    inst.clear_log()
    s, out = inst.deserialize(forged, state=keep)
    assert s == ERROR
    r = check_one_status_line(inst.log, ERROR, must_contain=["fmi2DeSerializeFMUstate"])
    assert "guid" in r.text.lower(), r
    assert out.value == st.value, "*s changed by a failed deserialization"


@forked()
def test_header_fields_checked_beyond_the_checksum(dut):
    """STATE-08 / STATE-09: magic, format version, GUID and payload length are validated in
    their own right: any change to a header byte (STATE-08 order: magic, version, GUID,
    payload length; here every byte up to 8 bytes past the GUID) with the CRC-32 recomputed
    is still refused."""
    inst = build(dut, SC)
    s, st = inst.get_state()
    _, data = inst.serialize(st)
    g = dut.guid.encode()
    g0 = data.find(g)
    assert g0 > 0, "GUID not found in the serialized state"
    accepted = []
    for i in range(0, g0 + len(g) + 8):
        for delta_ in (1, 0x80):
            b = bytearray(data[:-4])
            b[i] = (b[i] + delta_) & 0xFF
            forged = bytes(b) + struct.pack("<I", zlib.crc32(bytes(b)))
            inst.clear_log()
            s, out = inst.deserialize(forged)
            if s != ERROR:
                accepted.append((i, delta_, s))
            else:
                assert len(status_lines(inst.log)) == 1
    assert not accepted, f"header changes accepted with a valid checksum: {accepted[:10]}"


def _variants(data: bytes, rng: random.Random):
    n = len(data)
    cuts = sorted(set(list(range(0, min(n, 96))) + [n - 1, n - 2, n - 4, n - 5, n // 2] +
                      rng.sample(range(n), k=min(n, 80))))
    for c in cuts:
        if c < n:
            yield f"truncated to {c}", data[:c]
    yield "one extra byte", data + b"\0"
    yield "doubled", data + data
    for _ in range(200):
        i = rng.randrange(n * 8)
        b = bytearray(data)
        b[i // 8] ^= 1 << (i % 8)
        yield f"bit {i} flipped", bytes(b)
    for _ in range(40):
        ln = rng.choice([0, 1, 4, 8, 16, 64, n - 1, n, n + 1, 2 * n, rng.randrange(1, 4 * n)])
        yield f"random {ln} bytes", bytes(rng.randrange(256) for _ in range(ln))
    for _ in range(30):
        k = rng.randrange(1, n)
        yield f"valid prefix {k} + random", data[:k] + bytes(rng.randrange(256)
                                                           for _ in range(n - k))
    # header fields pushed to extremes (whatever the layout): every aligned u32/u64 in the
    # first 80 bytes set to 0xFF.. (a length field claiming huge sizes must not allocate)
    for off in range(0, min(80, n - 8), 4):
        b = bytearray(data)
        b[off:off + 8] = b"\xff" * 8
        yield f"0xff at {off}", bytes(b)


@forked(timeout=600)
def test_hostile_buffers_refused_without_crash(dut):
    """STATE-10 / STATE-09: a few hundred truncated, bit-flipped, random and extreme buffers:
    each is refused with fmi2Error and exactly one line, *s stays unchanged, no crash, no
    hang, no unbounded allocation."""
    rng = random.Random(20241215)
    inst = build(dut, SC)
    s, st = inst.get_state()
    _, data = inst.serialize(st)
    mem0 = anon_bytes()
    count = 0
    for label, buf in _variants(data, rng):
        if buf == data:
            continue
        keep = c_void_p(st.value)
        inst.clear_log()
        s, out = inst.deserialize(buf, state=keep)
        assert s == ERROR, f"{label}: accepted (status {s})"
        assert len(status_lines(inst.log)) == 1, f"{label}: {[str(r) for r in inst.log]}"
        assert out.value == st.value, f"{label}: *s changed"
        null = c_void_p()
        s, out = inst.deserialize(buf, state=null)
        assert s == ERROR and out.value is None, f"{label}: *s == NULL changed"
        count += 2
    assert count >= 600
    assert anon_bytes() - mem0 < 64 * 2**20, "memory grew by > 64 MB while refusing buffers"
    # the untouched original still works afterwards (from the Error state, SM-05)
    s, good = inst.deserialize(data)
    assert s == OK and inst.set_state(good) == OK
    assert inst.do_step(inst.time, H) == OK


@pytest.mark.slow
@forked(timeout=900)
def test_no_leak_over_state_cycles(dut):
    """STATE-11: 10^4 get / serialize / deserialize / free cycles without RSS growth
    (< 2 MB after a warm-up of 1000 cycles)."""
    inst = build(dut, SC)
    drive(inst, dut.md, 3)

    def cycle():
        s, st = inst.get_state()
        s2, data = inst.serialize(st)
        s3, st2 = inst.deserialize(data)
        assert s == s2 == s3 == OK
        assert inst.free_state(st) == OK and inst.free_state(st2) == OK

    for _ in range(1000):
        cycle()
    mem0 = anon_bytes()
    for _ in range(10_000):
        cycle()
    grown = anon_bytes() - mem0
    assert grown < 2 * 2**20, (f"anonymous resident memory grew by {grown / 2**20:.2f} MB "
                              "over 10^4 state cycles")


# ---- cross-process (fmpy), STATE-08 portability -------------------------------------------
_PROCESS_B = r"""
import sys, json, numpy as np, fmpy
fmu, state_file, out_file, t_saved, t_end, dt = sys.argv[1:7]
data = open(state_file, "rb").read()
res = fmpy.simulate_fmu(fmu, fmu_state=data, start_time=float(t_saved), stop_time=float(t_end),
                        output_interval=float(dt), timeout=600)
np.save(out_file, res, allow_pickle=False)
"""


@pytest.mark.slow
def test_resume_in_another_process(dut_session, tmp_path):
    """STATE-08 / STATE-04 (fmpy's pause/resume path): process A runs to t_saved with fmpy,
    serializes the state to a file and continues to t_end; process B (a fresh interpreter)
    resumes from the file with simulate_fmu(fmu_state=bytes, start_time=t_saved) -> outputs
    bit-identical to A's continuation and to an uninterrupted run."""
    from fmpy.fmi2 import FMU2Slave
    f = dut_session
    md = f.md
    tv = md.pick("Real", "parameter", "tunable", prefer=("eng_T_acc", "veh_C_rr"))
    params = {tv.name: in_range_value(tv)}   # must travel inside the state
    t_saved, t_end = 512 * DT, 1024 * DT
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(f.dir),
                    modelIdentifier=md.model_identifier, instanceName="A")
    fmu.instantiate()
    try:
        fmpy.simulate_fmu(str(f.dir), fmu_instance=fmu, stop_time=t_saved, output_interval=DT,
                          start_values=dict(params), terminate=False, set_stop_time=False,
                          timeout=600)
        st = fmu.getFMUstate()
        data = fmu.serializeFMUstate(st)
        fmu.freeFMUstate(st)
        cont = fmpy.simulate_fmu(str(f.dir), fmu_instance=fmu, start_time=t_saved,
                                 stop_time=t_end, output_interval=DT, initialize=False,
                                 terminate=False, timeout=600)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    (tmp_path / "state.bin").write_bytes(data)
    p = run_python(_PROCESS_B, f.path, tmp_path / "state.bin", tmp_path / "b.npy", t_saved,
                   t_end, DT)
    assert p.returncode == 0, p.stdout + p.stderr
    resumed = np.load(tmp_path / "b.npy")
    assert resumed.dtype == cont.dtype
    assert_bit_identical(cont, resumed, "process B vs process A continuation")
    full = fmpy.simulate_fmu(str(f.path), stop_time=t_end, output_interval=DT,
                             start_values=dict(params), set_stop_time=False, timeout=600)
    tail = full[full["time"] >= t_saved]
    assert_bit_identical(tail, cont, "paused/resumed vs uninterrupted run")


@pytest.mark.slow
def test_fmpy_pause_resume_same_instance(dut_session):
    """STATE-05, fmpy style: pause with getFMUState, continue, setFMUState, continue again via
    simulate_fmu(fmu_instance=..., initialize=False): both continuations bit-identical."""
    from fmpy.fmi2 import FMU2Slave
    f = dut_session
    md = f.md
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(f.dir),
                    modelIdentifier=md.model_identifier, instanceName="P")
    fmu.instantiate()
    try:
        fmpy.simulate_fmu(str(f.dir), fmu_instance=fmu, stop_time=256 * DT, output_interval=DT,
                          terminate=False, set_stop_time=False, timeout=600)
        st = fmu.getFMUstate()
        kw = dict(fmu_instance=fmu, start_time=256 * DT, stop_time=512 * DT,
                  output_interval=DT, initialize=False, terminate=False, timeout=600)
        r1 = fmpy.simulate_fmu(str(f.dir), **kw)
        fmu.setFMUstate(st)
        r2 = fmpy.simulate_fmu(str(f.dir), **kw)
        fmu.freeFMUstate(st)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    assert_bit_identical(r1, r2, "fmpy pause/resume")
