"""Handle lifetime (objects dropped or closed in any order) and many threads
calling into one sampler / grid at once."""
from __future__ import annotations

import gc
import itertools
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import adaptenv as ae
from adaptenv import sampler as ae_sampler
from conftest import sun_sky, uniforms
from test_light_grid import CELLS_X, CELLS_Y, learn, visibility


def build():
    m = ae.EnvMap(sun_sky(32, 16))
    s = ae.Sampler(m)
    g = ae.LightGrid(s, cells_x=CELLS_X, cells_y=CELLS_Y)
    learn(g, cells=[9, 10], points=4)
    g.commit()
    return {"map": m, "sampler": s, "grid": g}


def use(objs):
    u = uniforms(64, 1)
    if "grid" in objs:
        s = objs["grid"].sample(9, u)
        assert np.array_equal(objs["grid"].pdf(9, s["direction"]), s["pdf"])
    if "sampler" in objs:
        s = objs["sampler"].sample(u)
        assert np.array_equal(objs["sampler"].pdf(s["direction"]), s["pdf"])
    if "map" in objs:
        assert objs["map"].info.width == 32


@pytest.mark.parametrize("order", list(itertools.permutations(["map", "sampler", "grid"])))
def test_drop_in_any_order(order):
    objs = build()
    for name in order:
        del objs[name]
        gc.collect()
        use(objs)  # whatever is left still works


@pytest.mark.parametrize("order", list(itertools.permutations(["map", "sampler", "grid"])))
def test_close_in_any_order(order):
    objs = build()
    for name in order:
        obj = objs.pop(name)
        obj.close()
        obj.close()  # idempotent
        assert obj.closed
        with pytest.raises(ae.ClosedError):
            obj.info
        use(objs)


def test_context_managers():
    with ae.EnvMap(sun_sky(32, 16)) as m:
        with ae.Sampler(m) as s:
            g = ae.LightGrid(s, cells_x=4, cells_y=2)
        assert s.closed and not m.closed
    assert m.closed
    assert g.sample(0, [[0.5, 0.5]])["pdf"] > 0  # the grid keeps both alive
    with pytest.raises(ae.ClosedError):
        s.sample([[0.5, 0.5]])
    with pytest.raises(ae.ClosedError):
        ae.Sampler(m)
    assert "closed" in repr(m)


def test_reference_cycles_and_churn():
    for i in range(30):
        objs = build()
        objs["grid"].cycle = objs  # cycles through the Python objects
        objs["sampler"].cycle = objs["grid"]
        if i % 3 == 0:
            objs["map"].close()
        del objs
    gc.collect()
    # many short-lived children of one parent, the parent dropped first
    m = ae.EnvMap(sun_sky(16, 8))
    children = [ae.Sampler(m, num_threads=1) for _ in range(20)]
    del m
    gc.collect()
    for s in children:
        assert s.sample([[0.3, 0.7]])["pdf"] > 0
    assert children[0].envmap.info.width == 16


def test_many_threads_sample_at_once(sky_sampler):
    u = uniforms(4000, 31)
    ref_batch = sky_sampler.sample(u)
    ref_single = ae_sampler.sample_loop(ae.lib.ae_sampler_sample, (sky_sampler._h(),), u)
    barrier = threading.Barrier(8)

    def work(k):
        barrier.wait()
        out = []
        for _ in range(5):
            if k % 2:
                out.append(np.array_equal(sky_sampler.sample(u), ref_batch))
            else:
                s = ae_sampler.sample_loop(ae.lib.ae_sampler_sample, (sky_sampler._h(),), u[:1000])
                out.append(np.array_equal(s, ref_single[:1000]))
            out.append(np.array_equal(sky_sampler.pdf(ref_batch["direction"]), ref_batch["pdf"]))
        return all(out)

    with ThreadPoolExecutor(8) as ex:
        assert all(ex.map(work, range(8)))


def test_many_threads_learn_and_sample_a_grid(sky_sampler):
    """Reports from many threads at once give exactly the serial result (the
    sums do not depend on the order); sampling from many threads agrees."""
    serial = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y)
    learn(serial, cells=range(8, 16), points=12)
    serial.commit()

    parallel = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y)
    jobs = [(cell, p) for cell in range(8, 16) for p in range(12)]
    barrier = threading.Barrier(6)

    def report(chunk):
        barrier.wait()
        for cell, p in chunk:
            parallel.learn_point(cell, 7 + cell * 1000003 + p, lambda d, c=cell: visibility(c, d))

    threads = [threading.Thread(target=report, args=(jobs[k::6],)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    parallel.commit()
    assert parallel.save() == serial.save()

    u = uniforms(500, 32)
    ref = {cell: serial.sample(cell, u) for cell in range(8, 16)}

    def sample(cell):
        return all(np.array_equal(parallel.sample(cell, u), ref[cell]) for _ in range(4))

    with ThreadPoolExecutor(8) as ex:
        assert all(ex.map(sample, list(range(8, 16)) * 2))


def test_error_messages_are_per_thread(sky_sampler):
    barrier = threading.Barrier(4)

    def fail(k):
        barrier.wait()
        try:
            if k % 2:
                sky_sampler.sample([[2.0 + k, 0.5]])
            else:
                sky_sampler.tile_info(100000 + k)
        except ae.AdaptenvError as e:
            return e
        return None

    with ThreadPoolExecutor(4) as ex:
        errors = list(ex.map(fail, range(4)))
    for k, e in enumerate(errors):
        assert e is not None and e.message
        if k % 2:
            assert isinstance(e, ae.OutOfRangeError) and str(2 + k) in e.message
        else:
            assert str(100000 + k) in e.message, e.message
