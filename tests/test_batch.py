"""rotopt.batch: a batch evaluated in one call, split across devices, gives the numbers of one
evaluation per item; on two (forced) CPU devices the same as on one."""

import json
import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import rotopt
from rotopt import batch, laws
from rotopt import objectives as ob

PRIOR = rotopt.imu.grade("navigation")
BASE = rotopt.motion.Stationary(lat_deg=58.0)


def _laws():
    return [laws.get("2axis-16pos", dwell_s=d) for d in (60.0, 90.0, 120.0, 150.0, 200.0)]


def test_evaluate_matches_one_call_per_item():
    crit = ob.CycleResponse(PRIOR, BASE, duration_s=2 * 3600.0, n_samples=256, statistic="both")
    items = _laws()
    got = batch.evaluate(crit, batch.stack(items))
    one = eqx.filter_jit(crit)  # one compiled call per item (op by op, the first call takes 18 s)
    want = np.array([float(one(law)) for law in items])
    assert got.shape == (5,)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert len(set(np.round(got, 3))) == 5  # the items differ: the batch axis is not collapsed


def test_stack_and_evaluate_refuse_bad_batches():
    with pytest.raises(ValueError, match="trees"):
        batch.stack([])
    with pytest.raises(ValueError, match="same structure"):
        batch.stack([laws.get("2axis-16pos"), laws.get("2axis-calib")])
    with pytest.raises(ValueError, match="leading batch axis"):
        batch.evaluate(lambda x: x[0] + x[1], (jnp.zeros(3), jnp.zeros(4)))
    with pytest.raises(ValueError, match="devices"):
        batch.evaluate(lambda x: x, jnp.zeros(3), devices=[])


_TWO_DEVICES = textwrap.dedent(
    """
    import json, sys
    import jax, numpy as np
    import rotopt
    from rotopt import batch, laws
    from rotopt import objectives as ob
    from rotopt.optimize import anneal
    assert len(jax.devices()) == 2, jax.devices()
    prior = rotopt.imu.grade("navigation")
    base = rotopt.motion.Stationary(lat_deg=58.0)
    crit = ob.CycleResponse(prior, base, duration_s=2 * 3600.0, n_samples=256, statistic="both")
    items = batch.stack([laws.get("2axis-16pos", dwell_s=d) for d in (60.0, 90.0, 120.0, 150.0, 200.0)])
    sharded, n = batch.shard(items)
    leaf = sharded.step_angles_rad
    both = batch.evaluate(crit, items)
    one = batch.evaluate(crit, items, devices=jax.devices()[:1])
    start = laws.get("2axis-8pos", dwell_s=60.0)
    runs = [anneal(crit, start, iterations=2, population=3, seed=1, devices=d).loss
            for d in (None, jax.devices()[:1])]
    print(json.dumps({"n": n, "padded": int(leaf.shape[0]), "devices": len(leaf.sharding.device_set),
                      "shard_rows": sorted(int(s.data.shape[0]) for s in leaf.addressable_shards),
                      "both": both.tolist(), "one": one.tolist(), "anneal": runs}))
    """
)


def test_two_devices_give_the_numbers_of_one():
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2".strip()
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")  # the suite's own flags kept
    out = subprocess.run([sys.executable, "-c", _TWO_DEVICES], env=env, capture_output=True, text=True,
                         timeout=600, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert (r["n"], r["padded"], r["devices"], r["shard_rows"]) == (5, 6, 2, [3, 3])
    np.testing.assert_allclose(r["both"], r["one"], rtol=1e-12)
    assert r["anneal"][0] == pytest.approx(r["anneal"][1], rel=1e-12)
