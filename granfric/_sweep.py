"""Batch evaluation of cycle observables: chunked vmap, sharded over all JAX devices."""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._exact import stick_slip_cycle
from ._params import Apparatus, FrictionParams
from ._progress import progress_bar
from ._results import OBSERVABLES, Cycle

_FIELDS = (*OBSERVABLES, "regime_code", "status")


def _broadcast(params: FrictionParams, apparatus: Apparatus):
    """Broadcast every field to one common shape; return flat (N,) pytrees and the shape."""
    leaves = [jnp.asarray(x) for x in jax.tree.leaves((params, apparatus))]
    shape = np.broadcast_shapes(*(leaf.shape for leaf in leaves))
    flat = jax.tree.map(
        lambda x: np.broadcast_to(np.asarray(x, dtype=float), shape).reshape(-1),
        (params, apparatus),
    )
    return flat, shape


def _mesh():
    devices = np.array(jax.devices())
    return Mesh(devices, ("batch",))


@eqx.filter_jit
def _batched_cycle(params, apparatus, rtol, atol):
    return jax.vmap(lambda p, a: stick_slip_cycle(p, a, rtol=rtol, atol=atol))(params, apparatus)


@functools.lru_cache(maxsize=8)
def _sharded_cycle(rtol, atol, n_devices):
    """vmap of the cycle solver under ``shard_map``: each device loops over its own shard.

    With a plain sharded jit, every step of the batched solver loops ends in a
    cross-device reduction ("is any lane still running?"), so the devices step in
    lockstep; under shard_map each shard's loops stop when its own lanes are done.
    """
    mesh = _mesh()
    spec = PartitionSpec("batch")
    fn = jax.vmap(lambda p, a: stick_slip_cycle(p, a, rtol=rtol, atol=atol))
    return jax.jit(
        jax.shard_map(fn, mesh=mesh, in_specs=(spec, spec), out_specs=spec, check_vma=False)
    )


def sweep(
    params: FrictionParams,
    apparatus: Apparatus,
    *,
    chunk_size: int = 16384,
    rtol: float = 1e-7,
    atol: float = 1e-9,
    shard: bool = True,
    progress: bool = True,
) -> Cycle:
    """Cycle observables over a batch of apparatus and friction parameters (exact solver).

    Every field of ``params`` and ``apparatus`` may be an array; all are broadcast together
    (numpy rules), so a grid is ``Apparatus(k=k[:, None], M=M, V=V[None, :])`` and a point
    list is equal-length 1-D arrays. Points are evaluated by ``jax.vmap`` of
    :func:`stick_slip_cycle` in chunks of ``chunk_size`` (memory stays bounded whatever the
    batch size; the last chunk is padded so nothing recompiles), each chunk sharded over all
    JAX devices along the batch axis (``jax.sharding`` mesh, ``jax.shard_map``), so the same
    call uses every device of a multi-device or multi-host setup.

    Several processes (hosts): call ``jax.distributed.initialize`` in each before importing
    granfric, then make the same ``sweep`` call in every process. ``jax.devices()`` is then
    every process's devices; each process solves the points of its own devices' shards,
    and every process returns the whole result (gathered after each chunk). See
    docs/distributed.md.

    A point whose inputs are invalid or whose solve failed is flagged in ``status`` (see
    ``STATUSES``) with NaN observables; the rest of the batch is unaffected. (Invalid
    concrete values are already refused when the parameter objects are made.)

    Args:
        params, apparatus: the batch (any broadcast-compatible shapes).
        chunk_size: points per compiled call (rounded up to a multiple of the device count).
            Throughput is flat from 4096 to 16384; on XLA:CPU with several host devices,
            chunks of 65536 and more have been seen to hang in the cross-device reduction
            that every batched solver step performs, so stay at or below the default.
        rtol, atol: solver tolerances (dimensionless), as in :func:`stick_slip_cycle`. The
            sweep default (1e-7) is looser than a single call's (1e-8): observables are
            still accurate to ~1e-7 relative and large sweeps run twice as fast.
        shard: shard each chunk over ``jax.devices()`` (all processes' devices).
        progress: show a tqdm progress bar on stderr for sweeps taking more than a second
            (process 0 only, and only when stderr is a terminal; see ``granfric._progress``).

    Returns:
        A :class:`Cycle` whose fields are numpy arrays of the broadcast shape.
    """
    (flat_params, flat_apparatus), shape = _broadcast(params, apparatus)
    n = int(np.prod(shape, dtype=np.int64))
    # Points of similar dimensionless drive speed take similar solver paths; grouping them
    # keeps the batched solver loops from waiting on a few slow points in every chunk.
    with np.errstate(all="ignore"):
        drive = flat_apparatus.V / (flat_apparatus.g * np.sqrt(flat_apparatus.M / flat_apparatus.k))
    order = np.lexsort((flat_apparatus.k, np.nan_to_num(drive, nan=np.inf)))
    flat_params, flat_apparatus = jax.tree.map(lambda x: x[order], (flat_params, flat_apparatus))
    n_dev = len(jax.devices()) if shard else 1
    # Small batches are padded to a power of two so that varying sizes share compilations.
    wanted = min(chunk_size, 1 << max(n - 1, 1).bit_length())
    chunk = max(n_dev, int(math.ceil(wanted / n_dev)) * n_dev)
    sharding = NamedSharding(_mesh(), PartitionSpec("batch")) if shard and n_dev > 1 else None
    multi_process = jax.process_count() > 1
    out = {
        name: np.empty(n, dtype=np.int64 if name in ("regime_code", "status") else float)
        for name in _FIELDS
    }
    bar = progress_bar(n, "sweep", enabled=progress and jax.process_index() == 0, unit="point")
    for start in range(0, n, chunk):
        stop = min(start + chunk, n)

        def take(x):
            part = x[start:stop]
            if stop - start < chunk:  # pad with the chunk's first point; dropped below
                part = np.concatenate([part, np.repeat(part[:1], chunk - (stop - start))])
            if sharding is None:
                return part
            if multi_process:  # every process holds all points; it places its own shards
                return jax.make_array_from_callback(part.shape, sharding, lambda i: part[i])
            return jax.device_put(part, sharding)

        p_chunk = jax.tree.map(take, flat_params)
        a_chunk = jax.tree.map(take, flat_apparatus)
        if sharding is None:
            result = _batched_cycle(p_chunk, a_chunk, rtol, atol)
        else:
            result = _sharded_cycle(rtol, atol, n_dev)(p_chunk, a_chunk)
        if multi_process and sharding is not None:  # every process gets the whole chunk
            result = multihost_utils.process_allgather(result, tiled=True)
        for name in _FIELDS:
            out[name][start:stop] = np.asarray(getattr(result, name))[: stop - start]
        bar.update(stop - start)
    bar.close()
    unsorted = {}
    for name in _FIELDS:
        values = np.empty_like(out[name])
        values[order] = out[name]
        unsorted[name] = values.reshape(shape)
    return Cycle(**unsorted)
