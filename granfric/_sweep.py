"""Batch evaluation of cycle observables: chunked vmap, sharded over all JAX devices."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import _cache, _exported
from ._compile import jit
from ._exact import SolverOptions, _safe_apparatus, _safe_params, stick_slip_cycle
from ._params import Apparatus, FrictionParams
from ._progress import progress_bar
from ._results import OBSERVABLES, Cycle

#: Default points per compiled call. A vmapped solver loop runs until its slowest lane is
#: done, so a chunk of neighbouring (sorted) points wastes less than a wide one: 4096 gave
#: 115-124k cycles/s on 2 cores where 16384 gave 95k (benchmarks/bench_sweep.py).
DEFAULT_CHUNK_SIZE = 4096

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


@functools.lru_cache(maxsize=8)
def _compiled_cycle(rtol, atol, n_devices):
    """The batched cycle solver at fixed tolerances, jitted: one chunk of points in, a Cycle
    out; over several devices, a ``shard_map`` in which each device loops over its own shard.
    (``granfric._compile.jit``: compiled with granfric's options where it is called on its
    own, as part of the program where it is traced into one, as in :func:`_stored_cycle`.)

    With a plain sharded jit, every step of the batched solver loops ends in a
    cross-device reduction ("is any lane still running?"), so the devices step in
    lockstep; under shard_map each shard's loops stop when its own lanes are done.
    """
    batched = jax.vmap(lambda p, a: stick_slip_cycle(p, a, rtol=rtol, atol=atol))
    if n_devices == 1:
        return jit(batched)
    spec = PartitionSpec("batch")
    return jit(
        jax.shard_map(batched, mesh=_mesh(), in_specs=(spec, spec), out_specs=spec, check_vma=False)
    )


@functools.lru_cache(maxsize=8)
def _stored_cycle(rtol, atol, n_devices, chunk, cache_dir):
    """:func:`_compiled_cycle` for chunks of ``chunk`` points, kept on disk (``jax.export``).

    Tracing the cycle solver takes about two seconds, which a warm process would otherwise
    spend before the compilation cache can even be consulted; the exported program is read
    back instead (``granfric._exported``), and the executable comes from the compilation
    cache. ``cache_dir`` keys this in-process cache only, so a new cache directory is used.
    """
    del cache_dir
    sharding = NamedSharding(_mesh(), PartitionSpec("batch")) if n_devices > 1 else None
    # jax.export serializes trees of tuples, not granfric's classes: the program takes and
    # returns the leaves, and the classes are rebuilt around them here.
    in_tree = jax.tree.structure((_safe_params(), _safe_apparatus()))
    out_tree = jax.tree.structure(Cycle(**dict.fromkeys(_FIELDS, 0)))

    def on_leaves(*leaves):
        solve = _compiled_cycle(rtol, atol, n_devices)
        return tuple(jax.tree.leaves(solve(*jax.tree.unflatten(in_tree, leaves))))

    example = [jax.ShapeDtypeStruct((chunk,), jnp.float64, sharding=sharding)] * in_tree.num_leaves
    key = f"sweep rtol={rtol!r} atol={atol!r} devices={n_devices} chunk={chunk}"
    program = _exported.exported_jit(on_leaves, example, key, "sweep")

    def call(params, apparatus):
        return jax.tree.unflatten(out_tree, program(*jax.tree.leaves((params, apparatus))))

    return call


def sweep(
    params: FrictionParams,
    apparatus: Apparatus,
    *,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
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
    call uses every device of a multi-device or multi-host setup. With the compilation cache
    on (:func:`granfric.enable_compilation_cache`, as the command line has it), the chunk
    program is also kept on disk (``jax.export``), so a later process neither traces nor
    compiles it.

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
            The points are sorted by dimensionless drive speed first, and a chunk costs as
            much as its slowest point in every solver loop, so smaller chunks of similar
            points waste less; below about 2048 the per-call overhead shows. On XLA:CPU with
            several host devices, chunks of 65536 and more have been seen to hang in a
            cross-device reduction, so stay well below that.
        rtol, atol: solver tolerances (dimensionless), as in :func:`stick_slip_cycle`. The
            sweep default (1e-7) is looser than a single call's (1e-8): observables are
            still accurate to ~1e-7 relative and large sweeps run twice as fast.
        shard: shard each chunk over ``jax.devices()`` (all processes' devices).
        progress: show a tqdm progress bar on stderr for sweeps taking more than a second
            (process 0 only, and only when stderr is a terminal; see ``granfric._progress``).

    Returns:
        A :class:`Cycle` whose fields are numpy arrays of the broadcast shape.
    """
    # Checked as a single solve's are; plain floats then key the compiled chunk programs.
    checked = SolverOptions(rtol=rtol, atol=atol)
    rtol, atol = float(checked.rtol), float(checked.atol)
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
    sharding = NamedSharding(_mesh(), PartitionSpec("batch")) if n_dev > 1 else None
    multi_process = jax.process_count() > 1
    cache_dir = _cache.active_cache_dir()
    if multi_process or cache_dir is None:
        solve = _compiled_cycle(rtol, atol, n_dev)
    else:
        solve = _stored_cycle(rtol, atol, n_dev, chunk, cache_dir)
    out = {
        name: np.empty(n, dtype=np.int64 if name in ("regime_code", "status") else float)
        for name in _FIELDS
    }
    bar = progress_bar(n, "sweep", enabled=progress and jax.process_index() == 0, unit="point")

    def collect(start, stop, result):
        if multi_process and sharding is not None:  # every process gets the whole chunk
            result = multihost_utils.process_allgather(result, tiled=True)
        for name in _FIELDS:
            out[name][start:stop] = np.asarray(getattr(result, name))[: stop - start]
        bar.update(stop - start)

    # The next chunk is dispatched before the previous one's results are read back, so with
    # asynchronous dispatch a device need not wait for Python between chunks (XLA:CPU runs
    # most of a sharded call before returning, so on CPU this gains little).
    pending = None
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
        result = solve(p_chunk, a_chunk)
        if pending is not None:
            collect(*pending)
        pending = (start, stop, result)
    if pending is not None:
        collect(*pending)
    bar.close()
    unsorted = {}
    for name in _FIELDS:
        values = np.empty_like(out[name])
        values[order] = out[name]
        unsorted[name] = values.reshape(shape)
    return Cycle(**unsorted)
