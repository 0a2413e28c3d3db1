"""Explicit vector loops of SGM's hot kernels (numba intrinsics emitting LLVM vector IR): the
sweeps' per-pixel work, and the Hamming cost's row. Vectors of :data:`VECTOR_BYTES`: 512 bits where the
CPU has AVX-512BW, else 256.

Left to numba's loop vectoriser, each path at each pixel was its own loop over the D
disparities, with runtime alias checks and spilled addresses, and the chain's sum a fifth
loop reading back what the four had just stored. :func:`chain_pixel` does a chain's paths and
their sum in one pass over ``n`` vectors of ``lanes`` disparities (:data:`LANES`), loading
the cost once for all paths, with no checks: the caller passes ranges that do not overlap and
handles the disparities past ``n * lanes`` itself. Element-wise the arithmetic is the scalar
code's in the same order (uint16 wraps; float32 adds without reassociation), so results are
bit-identical to it. :func:`chain_row` runs a whole image row of a chain in one kernel (the pixel
loop's offsets and minima too), loading each predecessor vector once and shuffling its neighbours at
d -+ 1 from it, which lets the sweep update its scratch in place.

Arrays are 1-D C-contiguous; offsets are element indices. The files inlining these carry this
file's digest (``KERNEL_SOURCES``), so that numba's cache of theirs, keyed on their own text,
follows an edit here.
"""

from __future__ import annotations

import llvmlite.binding as ll
from llvmlite import ir
from numba.core import cgutils, config, types
from numba.extending import intrinsic, overload


def _vector_bytes() -> int:
    """64 where numba compiles for a CPU with AVX-512BW (its 512-bit registers hold 32 uint16 lanes), else 32
    (AVX2; LLVM splits the vectors on machines with narrower ones). The CPU is the host unless
    ``NUMBA_CPU_NAME`` names another (then ``NUMBA_CPU_FEATURES`` says what it has); numba's cache is
    keyed on that CPU, so a cached kernel always has this width."""
    if config.CPU_NAME:
        features = config.CPU_FEATURES or ""
    else:
        features = ll.get_host_cpu_features().flatten()
    return 64 if "+avx512bw" in features.split(",") else 32


VECTOR_BYTES = _vector_bytes()
LANES = {types.uint16: VECTOR_BYTES // 2, types.float32: VECTOR_BYTES // 4}
STORE, ADD, SUMS, KEYS, MINS = 0, 1, 2, 3, 4  # what chain_pixel does with the chain's sum (see there)
_I32, _I64 = ir.IntType(32), ir.IntType(64)


def lanes(a):
    """Lanes of one vector of ``a``'s dtype (callable in numba code)."""
    return VECTOR_BYTES // a.itemsize


@overload(lanes, inline="always")
def _lanes_impl(a):
    n = LANES[a.dtype]
    return lambda a: n


def _splat(builder, vt, x):
    v = builder.insert_element(ir.Constant(vt, ir.Undefined), x, _I32(0))
    return builder.shuffle_vector(v, ir.Constant(vt, ir.Undefined), ir.Constant(ir.VectorType(_I32, vt.count), [0] * vt.count))


def _min(builder, dtype, a, b):
    lt = builder.fcmp_ordered("<", a, b) if isinstance(dtype, types.Float) else builder.icmp_unsigned("<", a, b)
    return builder.select(lt, a, b)


def _add(builder, dtype, a, b):
    return builder.fadd(a, b) if isinstance(dtype, types.Float) else builder.add(a, b)


def _reduce_min(builder, dtype, v):
    """The smallest lane of vector ``v`` (integers: LLVM's reduction, x86 ``phminposuw`` for uint16)."""
    if not isinstance(dtype, types.Float):
        name = f"llvm.vector.reduce.umin.v{v.type.count}i{dtype.bitwidth}"
        return builder.call(cgutils.get_or_insert_function(builder.module, ir.FunctionType(v.type.element, [v.type]), name), [v])
    n = v.type.count
    while n > 1:
        n //= 2
        mask = ir.Constant(ir.VectorType(_I32, v.type.count), [n + i if i < n else i for i in range(v.type.count)])
        v = _min(builder, dtype, v, builder.shuffle_vector(v, ir.Constant(v.type, ir.Undefined), mask))
    return builder.extract_element(v, _I32(0))


def _prefetch(builder, ptr):
    """Ask the CPU to fetch the cache line at ``ptr`` ahead of use (read, kept in all caches)."""
    i8p = ir.IntType(8).as_pointer()
    # the typed-pointer name; newer LLVMs upgrade it to their opaque-pointer one
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, _I32, _I32, _I32]),
                                        "llvm.prefetch.p0i8")
    builder.call(fn, [builder.bitcast(ptr, i8p), _I32(0), _I32(3), _I32(1)])


class _Vectors:
    """Unaligned vectors of ``lanes`` elements in the intrinsic's array arguments, by position."""

    def __init__(self, context, builder, sig, args, lanes):
        self.builder = builder
        self._arrays = {i: (context.make_array(t)(context, builder, v).data, ir.VectorType(context.get_value_type(t.dtype), lanes),
                            t.dtype.bitwidth // 8)
                        for i, (t, v) in enumerate(zip(sig.args, args)) if isinstance(t, types.Array)}

    def _ptr(self, arg, offset):
        data, vt, size = self._arrays[arg]
        return self.builder.bitcast(self.builder.gep(data, [offset]), vt.as_pointer()), size

    def prefetch(self, arg, offset):
        _prefetch(self.builder, self._ptr(arg, offset)[0])

    def load(self, arg, offset):
        p, size = self._ptr(arg, offset)
        return self.builder.load(p, align=size)

    def store(self, value, arg, offset):
        p, size = self._ptr(arg, offset)
        self.builder.store(value, p, align=size)


class _Pixel:
    """Emits one pixel of a chain (:func:`chain_pixel`'s pass for one number of paths and one mode) into
    the code of an intrinsic whose array arguments ``at`` names by position (B, cost, S, sums, keys, idx)."""

    def __init__(self, context, builder, sig, args, at, dt, cost_dt, P1, big):
        self.builder, self.dt, self.cost_dt, self.at = builder, dt, cost_dt, at
        self.lanes = lanes = LANES[dt]
        self.a = _Vectors(context, builder, sig, args, lanes)
        self.vt, self.kt = vt, kt = ir.VectorType(context.get_value_type(dt), lanes), ir.VectorType(_I32, lanes)
        self.p1, self.bg = _splat(builder, vt, P1), _splat(builder, vt, big)
        self.top = (ir.Constant(vt, [ir.Undefined] * lanes) if dt == types.float32
                    else ir.Constant(vt, [(1 << dt.bitwidth) - 1] * lanes))
        self.lane_d = ir.Constant(vt, list(range(lanes)))  # MINS: lane l of vector j is d = j * lanes + l
        self.accs = [cgutils.alloca_once(builder, vt) for _ in range(4)]
        self.kacc = cgutils.alloca_once(builder, kt)
        self.vacc, self.vidx, self.dvec = (cgutils.alloca_once(builder, vt) for _ in range(3))

    def splat(self, x):
        return _splat(self.builder, self.vt, x)

    def emit(self, paths, md, srcs, dsts, pms, jumps, co, count, ahead, whole=False):
        """Returns (the 4 paths' minima, ``big`` past ``paths``; the key result, i32) as :func:`chain_pixel`'s.
        ``pms``, ``jumps``: vectors; offsets: intp values. ``whole``: the ``count`` vectors are all the
        disparities, between the sentinels ``big`` at 0 and D + 1 of each src (and one vector past D + 1
        is readable): each predecessor vector is then loaded once, aligned, and its neighbours at d -+ 1
        are shuffled from it and the vectors beside it (which are loaded anyway, or the sentinel), where
        two loads crossing cache lines had taken twice a load's slots."""
        builder, a, dt, lanes, at, vt, kt = self.builder, self.a, self.dt, self.lanes, self.at, self.vt, self.kt
        # the cost and sum of a pixel further on the chain's way, a 64-byte line at a time (the backward
        # chain walks each row right to left, which the hardware prefetcher of some CPUs, AMD Zen, does not follow)
        for arg, size in ((at["cost"], self.cost_dt.bitwidth // 8), (at["S"], dt.bitwidth // 8)):
            per_line = 64 // size
            lines = builder.udiv(builder.add(builder.mul(count, _I64(lanes)), _I64(per_line - 1)), _I64(per_line))
            with cgutils.for_range(builder, lines) as loop:
                a.prefetch(arg, builder.add(ahead, builder.mul(loop.index, _I64(per_line))))
        for acc in self.accs:
            builder.store(self.bg, acc)
        builder.store(ir.Constant(kt, [0xFFFFFFFF] * lanes), self.kacc)
        for slot, v in zip((self.vacc, self.vidx, self.dvec), (self.top, self.lane_d, self.lane_d)):
            builder.store(v, slot)
        if whole:  # per path the vector before this one (the sentinel first) and this one
            prevs = [cgutils.alloca_once_value(builder, self.bg) for _ in range(paths)]
            curs = [cgutils.alloca_once_value(builder, a.load(at["B"], builder.add(srcs[p], _I64(1)))) for p in range(paths)]
            down, up = (ir.Constant(ir.VectorType(_I32, lanes), [k + i for i in range(lanes)]) for k in (lanes - 1, 1))  # d -+ 1
        with cgutils.for_range(builder, count) as loop:
            off = builder.mul(loop.index, _I64(lanes))
            cv = a.load(at["cost"], builder.add(co, off))
            if self.cost_dt != dt:  # uint8 costs, uint16 sums
                cv = builder.zext(cv, vt)
            t = None
            for p in range(paths):
                s = builder.add(srcs[p], off)
                if whole:
                    mid, nxt = builder.load(curs[p]), a.load(at["B"], builder.add(s, _I64(1 + lanes)))
                    lo, hi = builder.shuffle_vector(builder.load(prevs[p]), mid, down), builder.shuffle_vector(mid, nxt, up)
                    builder.store(mid, prevs[p])
                    builder.store(nxt, curs[p])
                else:
                    lo, mid, hi = (a.load(at["B"], builder.add(s, _I64(j))) for j in range(3))
                step = _add(builder, dt, _min(builder, dt, lo, hi), self.p1)
                v = _min(builder, dt, _min(builder, dt, mid, step), jumps[p])
                L = (builder.fsub(builder.fadd(cv, v), pms[p]) if dt == types.float32
                     else builder.sub(builder.add(cv, v), pms[p]))
                a.store(L, at["B"], builder.add(builder.add(dsts[p], off), _I64(1)))
                builder.store(_min(builder, dt, builder.load(self.accs[p]), L), self.accs[p])
                t = L if t is None else _add(builder, dt, t, L)
            where = builder.add(co, off)
            if md != STORE:
                t = _add(builder, dt, a.load(at["S"], where), t)
            if md in (STORE, ADD):
                a.store(t, at["S"], where)
            elif md in (SUMS, MINS):
                a.store(t, at["sums"], off)
                if md == MINS:  # a strictly lower sum: the lane's first d of it
                    vacc, vidx, dvec = self.vacc, self.vidx, self.dvec
                    lt = builder.icmp_unsigned("<", t, builder.load(vacc))
                    builder.store(builder.select(lt, t, builder.load(vacc)), vacc)
                    builder.store(builder.select(lt, builder.load(dvec), builder.load(vidx)), vidx)
                    builder.store(builder.add(builder.load(dvec), self.splat(vt.element(lanes))), dvec)
            else:
                key = builder.or_(builder.shl(builder.zext(t, kt), _splat(builder, kt, _I32(16))), a.load(at["idx"], off))
                a.store(key, at["keys"], off)
                builder.store(_min(builder, types.uint32, builder.load(self.kacc), key), self.kacc)
        kres = _I32(0xFFFFFFFF)
        if md == KEYS:
            kres = _reduce_min(builder, types.uint32, builder.load(self.kacc))
        elif md == MINS:  # the lowest sum, and the smallest first d of the lanes that hold it
            v = builder.load(self.vacc)
            b = _reduce_min(builder, dt, v)
            at_b = builder.icmp_unsigned("==", v, self.splat(b))
            d = _reduce_min(builder, dt, builder.select(at_b, builder.load(self.vidx), self.top))
            kres = builder.or_(builder.shl(builder.zext(b, _I32), _I32(16)), builder.zext(d, _I32))
        return [_reduce_min(builder, dt, builder.load(acc)) for acc in self.accs], kres


def _sweep_types(B, cost, S):
    """Whether a sweep's arrays have types the kernels take: sums uint16 or float32, cost of that dtype or uint8."""
    dt = B.dtype
    return dt in LANES and S.dtype == dt and (cost.dtype == dt or (dt == types.uint16 and cost.dtype == types.uint8))


@intrinsic
def chain_pixel(typingctx, B, src, dst, cost, co, pm, jump, P1, big, S, keys, sums, idx, npaths, mode, n, ahead):
    """One chain of paths at one pixel, over the first ``n * lanes`` disparities, in one pass.

    Path ``p < npaths`` (2 or 4; ``src``, ``dst``, ``pm``, ``jump``: 4-tuples): ``L_p(d) =
    B[dst[p] + 1 + d] = (C(d) + min(B[src[p] + 1 + d], min(B[src[p] + d], B[src[p] + 2 + d]) + P1,
    jump[p])) - pm[p]`` with ``C(d) = cost[co + d]``; the chain's sum ``T = ((L_0 + L_1) + L_2) + L_3``
    (2 paths: ``L_0 + L_1``), then by ``mode``: STORE ``S[co + d] = T``; ADD ``S[co + d] += T``; SUMS
    ``sums[d] = S[co + d] + T``; KEYS (uint16) ``keys[d] = (S[co + d] + T) << 16 | idx[d]`` (uint32);
    MINS (uint16) as SUMS, and finds the lowest sum and its smallest d. ``B``, ``S``, ``sums`` of one
    dtype (uint16 or float32), ``cost`` of it too or uint8 (with uint16). ``cost`` and ``S`` at offset
    ``ahead`` (a pixel further on) are prefetched.

    Returns ``(m_0, m_1, m_2, m_3, kb)``: each path's minimum over these disparities and ``big``
    (``big`` for p >= npaths), and the smallest key (KEYS) or ``lowest sum << 16 | its d`` (MINS,
    ``0xFFFF << 16`` when n = 0); 0xFFFFFFFF in the other modes.
    """
    if not _sweep_types(B, cost, S):
        return None
    dt = B.dtype
    retty = types.Tuple((dt, dt, dt, dt, types.uint32))
    # the modes this dtype can take: KEYS needs uint16 sums, SUMS a buffer of the sums' dtype
    modes = [STORE, ADD] + ([SUMS] if sums.dtype == dt else []) + (
        [KEYS] if dt == types.uint16 and keys.dtype == idx.dtype == types.uint32 else []) + (
        [MINS] if dt == types.uint16 and sums.dtype == dt else [])

    def codegen(context, builder, sig, args):
        ty = sig.args

        def scalar(i, to=types.intp):
            return context.cast(builder, args[i], ty[i], to)

        px = _Pixel(context, builder, sig, args, dict(B=0, cost=3, S=9, keys=10, sums=11, idx=12), dt, cost.dtype,
                    scalar(7, dt), scalar(8, dt))
        srcs, dsts = ([context.cast(builder, v, ty[i].dtype, types.intp) for v in cgutils.unpack_tuple(builder, args[i])]
                      for i in (1, 2))
        pms, jumps = ([px.splat(context.cast(builder, v, ty[i].dtype, dt)) for v in cgutils.unpack_tuple(builder, args[i])]
                      for i in (5, 6))
        co, npv, mdv, count, ahead = scalar(4), scalar(13), scalar(14), scalar(15), scalar(16)
        res = [cgutils.alloca_once_value(builder, scalar(8, dt)) for _ in range(4)]
        kres = cgutils.alloca_once_value(builder, _I32(0xFFFFFFFF))
        done = builder.append_basic_block("chain_pixel.done")
        switch = builder.switch(builder.add(builder.mul(npv, _I64(4)), mdv), done)  # one variant per paths and mode
        for paths in (2, 4):
            for md in modes:
                block = builder.append_basic_block(f"chain_pixel.{paths}.{md}")
                switch.add_case(_I64(paths * 4 + md), block)
                builder.position_at_end(block)
                ms, kb = px.emit(paths, md, srcs, dsts, pms, jumps, co, count, ahead)
                for slot, m in zip(res, ms):
                    builder.store(m, slot)
                builder.store(kb, kres)
                builder.branch(done)
        builder.position_at_end(done)
        return context.make_tuple(builder, retty, [builder.load(r) for r in res] + [builder.load(kres)])

    return retty(B, src, dst, cost, co, pm, jump, P1, big, S, keys, sums, idx, npaths, mode, n, ahead), codegen


@intrinsic
def chain_row(typingctx, B, cost, S, sums, M, pr, best, below, above, P1, big, geometry, ph, npaths, mode):
    """A whole image row of one chain: :func:`chain_pixel` at each pixel, in the chain's order, for the
    modes STORE, ADD and MINS over ``D = n * lanes`` disparities (no tail), with the pixel loop's
    bookkeeping (offsets, the predecessors' minima, the jumps) done here too, so none of it goes back
    and forth through numba's pixel loop. ``geometry`` = (W, D, Dp, forward, row, ahead, hb, dst_0, dst_1,
    dst_2, src_0, src_1, src_2), in :func:`gstereo.sgm.aggregate._sweep`'s scratch layout: ``row`` = y * W,
    ``ahead`` the prefetch distance in elements, ``hb`` the horizontal path's first column (its slots),
    image column c's path j (the vertical one, then the diagonals) written at column ``dst_j + c + 1`` of
    ``B`` (of Dp values each) and ``M`` (the minima), its predecessor read at ``src_j + c + 1`` (both the same
    column where the sweep updates the rows in place). ``pr`` the row's P2 (path j at j * W), ``ph`` the
    horizontal predecessor's minimum at the row's start. MINS writes each pixel's winner key and the
    sums at the winner's d -+ 1 (clamped to the range) to ``best``, ``below``, ``above`` at its column;
    the WTA itself is the caller's. One vector past the last column is read (not used): ``B`` needs it."""
    dt = B.dtype
    if (not _sweep_types(B, cost, S) or not sums.dtype == M.dtype == pr.dtype == below.dtype == above.dtype == dt
            or best.dtype != types.uint32 or not isinstance(geometry, types.UniTuple)):
        return None
    modes = [STORE, ADD] + ([MINS] if dt == types.uint16 else [])

    def codegen(context, builder, sig, args):
        ty = sig.args

        def scalar(i, to=types.intp):
            return context.cast(builder, args[i], ty[i], to)

        px = _Pixel(context, builder, sig, args, dict(B=0, cost=1, S=2, sums=3), dt, cost.dtype, scalar(9, dt), scalar(10, dt))
        W, D, Dp, fw, row, ahead_d, hb, *bases = (context.cast(builder, v, ty[11].dtype, types.intp)
                                                  for v in cgutils.unpack_tuple(builder, args[11]))
        forward = builder.icmp_unsigned("!=", fw, _I64(0))
        npv, mdv = scalar(13), scalar(14)
        sums_, M_, pr_, best_, below_, above_ = (context.make_array(ty[i])(context, builder, args[i]).data
                                                 for i in (3, 4, 5, 6, 7, 8))
        ph = cgutils.alloca_once_value(builder, scalar(12, dt))
        one, two = _I64(1), _I64(2)
        done = builder.append_basic_block("chain_row.done")
        switch = builder.switch(builder.add(builder.mul(npv, _I64(4)), mdv), done)
        for paths in (2, 4):
            ndir = paths - 1
            for md in modes:
                block = builder.append_basic_block(f"chain_row.{paths}.{md}")
                switch.add_case(_I64(paths * 4 + md), block)
                builder.position_at_end(block)
                count = builder.udiv(D, _I64(px.lanes))
                with cgutils.for_range(builder, W) as loop:
                    t = loop.index
                    x = builder.select(forward, t, builder.sub(builder.sub(W, one), t))
                    c = builder.add(x, one)
                    co = builder.mul(builder.add(row, x), D)
                    ahead = builder.select(forward, builder.add(co, ahead_d), builder.sub(co, ahead_d))
                    odd = builder.and_(t, one)
                    rh = builder.mul(builder.add(hb, builder.add(one, odd)), Dp)
                    prev = builder.select(builder.icmp_unsigned("==", t, _I64(0)), _I64(0), builder.sub(two, odd))
                    sh = builder.mul(builder.add(hb, prev), Dp)
                    # the paths from the previous row: vertical, then (8 paths) the diagonals from x - 1 and x + 1
                    cols = [builder.add(bases[j], c) for j in range(ndir)]
                    pcols = [builder.add(bases[3 + j], c) for j in range(ndir)]
                    pm = [builder.load(builder.gep(M_, [pc])) for pc in pcols] + [builder.load(ph)]
                    jump = [_add(builder, dt, m, builder.load(builder.gep(pr_, [builder.add(builder.mul(_I64(j), W), x)])))
                            for j, m in enumerate(pm)]
                    srcs = [builder.mul(pc, Dp) for pc in pcols] + [sh]
                    dsts = [builder.mul(cc, Dp) for cc in cols] + [rh]
                    ms, kb = px.emit(paths, md, srcs, dsts, [px.splat(v) for v in pm], [px.splat(v) for v in jump],
                                     co, count, ahead, whole=True)
                    for cc, m in zip(cols, ms):
                        builder.store(m, builder.gep(M_, [cc]))
                    builder.store(ms[ndir], ph)
                    if md == MINS:
                        bd = builder.zext(builder.trunc(kb, ir.IntType(16)), _I64)
                        lo = builder.sub(bd, builder.zext(builder.icmp_unsigned("!=", bd, _I64(0)), _I64))
                        hi = builder.add(bd, builder.zext(builder.icmp_unsigned("<", builder.add(bd, one), D), _I64))
                        builder.store(kb, builder.gep(best_, [x]))
                        builder.store(builder.load(builder.gep(sums_, [lo])), builder.gep(below_, [x]))
                        builder.store(builder.load(builder.gep(sums_, [hi])), builder.gep(above_, [x]))
                builder.branch(done)
        builder.position_at_end(done)
        return context.get_dummy_value()

    return types.void(B, cost, S, sums, M, pr, best, below, above, P1, big, geometry, ph, npaths, mode), codegen


@intrinsic
def hamming_planes(typingctx, codes, ci, cstep, planes, b, stride, count, out, o, ostep, n, npix):
    """For each pixel p < ``npix`` of a run: ``out[o + p * ostep + d] = sum over j < count of
    popcount(byte j of a ^ planes[j * stride + b - p + d])`` for the first ``n * 32`` d, with ``a =
    codes[ci + p * cstep]`` (``cstep`` +1 or -1): the Hamming distances of census code ``a`` (uint32 or
    uint64) and the codes whose bytes ``planes`` (uint8) holds plane by plane, ``count`` planes (the
    codes' bytes that are not all zero); one pixel on, the window of codes moves one to the left. 32
    one-byte popcounts a vector (``vpshufb`` nibble tables on AVX2) and no widening: a 24-bit census
    costs 3 of them per 32 disparities, where 32-bit lanes took 4 times the work. A whole run in one
    loop: the per-pixel work of a numba loop around it (indices, the call) cost as much as the
    popcounts; 64 a vector (AVX-512) measured no faster: the row's stores are what it waits on. ``out`` uint8
    or uint16; offsets are element indices."""
    if (planes.dtype != types.uint8 or out.dtype not in (types.uint8, types.uint16)
            or codes.dtype not in (types.uint32, types.uint64)):
        return None
    lanes = 32

    def codegen(context, builder, sig, args):
        ty = sig.args
        v = _Vectors(context, builder, sig, args, lanes)
        byte = ir.VectorType(ir.IntType(8), lanes)
        cost = ir.VectorType(context.get_value_type(out.dtype), lanes)
        ci, cs, b_, s_, k_, o_, os_, nv, npx = (context.cast(builder, args[i], ty[i], types.intp)
                                                 for i in (1, 2, 4, 5, 6, 8, 9, 10, 11))
        code_t = context.get_value_type(codes.dtype)
        cptr = context.make_array(ty[0])(context, builder, args[0]).data
        ctpop = cgutils.get_or_insert_function(builder.module, ir.FunctionType(byte, [byte]), "llvm.ctpop.v32i8")
        nbytes = codes.dtype.bitwidth // 8
        for k in range(1, nbytes + 1):  # one loop per plane count: no test inside
            with builder.if_then(builder.icmp_unsigned("==", k_, _I64(k))):
                with cgutils.for_range(builder, npx) as pix:
                    p = pix.index
                    code = builder.load(builder.gep(cptr, [builder.add(ci, builder.mul(p, cs))]))
                    code = builder.zext(code, _I64) if code_t.width < 64 else code
                    split = [_splat(builder, byte, builder.trunc(builder.lshr(code, _I64(8 * j)), ir.IntType(8)))
                             for j in range(k)]
                    at0, out0 = builder.sub(b_, p), builder.add(o_, builder.mul(p, os_))
                    with cgutils.for_range(builder, nv) as loop:
                        off = builder.mul(loop.index, _I64(lanes))
                        at = builder.add(at0, off)
                        acc = None
                        for j in range(k):
                            bits = builder.call(ctpop, [builder.xor(split[j], v.load(3, builder.add(at, builder.mul(s_, _I64(j)))))])
                            acc = bits if acc is None else builder.add(acc, bits)
                        v.store(acc if out.dtype == types.uint8 else builder.zext(acc, cost), 7, builder.add(out0, off))
        return context.get_dummy_value()

    return types.void(codes, ci, cstep, planes, b, stride, count, out, o, ostep, n, npix), codegen
