"""All eigenvalues of a small dense symmetric matrix, fast, for the controller's hot loop.

What it is for
--------------
Every ``critic.rank_every`` steps the controller checks the rank and sigma_min of its replay
sums: the eigenvalues of S_phiphi / n_eff (``ReplaySums.rank_check`` in replay.py; the numba
backend's ``fast._sums_rank``), p = 45 quadratic features for the two-link arm.  That used
LAPACK dsyevd through np.linalg.eigvalsh, ~51 us per 45x45 call, most of it in dsytrd and dsterf
running a generic, unvectorised code path at this size.  :func:`eigvalsh_inplace` does the same
job in ~11 us for the replay matrices (~8 us for a rank-10 PSD one, ~17 us for a random
indefinite one, which needs more QL sweeps), without allocating:

    work = np.empty(eig_work_size(p)); w = np.empty(p)      # once
    info = eigvalsh_inplace(A, w, work)   # A (p, p) float64, only its lower triangle is read
                                          # (A is not modified); w ascending when info == 0

Algorithm
---------
1. Copy the lower triangle of A into a 64-byte aligned, zero-padded, row-major work matrix W
   (leading dimension ld = p rounded up to 8), mirror it into the upper triangle by 8x8 register
   transposes, check that every entry is finite (return -1 otherwise; the upper triangle of A is
   never read) and scale W by a power of two so that max |w_ij| is in [0.5, 1): exact, and it
   keeps every intermediate far from overflow and underflow (eigenvalues are scaled back).
2. Householder reduction to tridiagonal form, eigenvalue-only (EISPACK tred1 / LAPACK dsytd2,
   rows n-1 down to 2): u from row i, p = W u, q = tau p - (tau/2)(tau p.u) u,
   W -= u q^T + q u^T.  The rank-2 update of one step and the product W u of the next are a
   single sweep over W, done 8 rows at a time by an explicit 8-wide (AVX-512) kernel: a numba
   intrinsic emitting LLVM vector IR (numba's own loop vectoriser puts alias checks and scalar
   tails around every short row loop, which cost more than the arithmetic at p = 45; without
   AVX-512 LLVM splits the vectors, correct but slower).
3. Eigenvalues of the tridiagonal by root-free implicit QL/QR with LAPACK dsterf's driver
   (splitting, per-block power-of-two scaling, QL or QR end chosen by the smaller |d|, QR done
   as QL on the reversed block, dlae2 for 2x2 blocks, Wilkinson shift, at most 30 p sweeps;
   nonzero return if that does not converge), with one change in the deflation test:
   e_i is dropped when |e_i| <= eps ||T|| (absolute; dsterf's relative test keeps iterating on
   clusters of tiny eigenvalues, e.g. the null space of a rank-deficient PSD matrix, for
   accuracy this routine does not promise anyway).
4. Insertion sort (ascending), undo the scaling.

The QL sweep
------------
Pal-Walker-Kahan's root-free sweep (dsterf) carries p_k, c_k, gamma_k through two dependent
divisions per step (~35-40 cycles a step here).  With u_k = gamma_k / c_k (the pivots of the
LDL^T factorisation of T - sigma I) it is algebraically the same as

    u_k = num_k / den_k:  num_k = (d_k - sigma) num_{k-1} - e_k^2 den_{k-1},  den_k = num_{k-1}
    Omega_k = e_k^2 Omega_{k-1} + den_k^2            (Omega_k / Omega_{k-1} = r_k = p_k + e_k^2)
    gamma_k = num_k den_k / Omega_k,   new e_{k+1}^2 = s_{k-1} r_k
            = (e_{k-1}^2 Omega_{k-2} / Omega_{k-1}) (Omega_k / Omega_{k-1})

whose loop-carried chains (num, Omega) are one fused multiply-add each and whose single
division 1 / Omega_k is off them (:func:`_sweep_fast`, ~9 cycles a step).  Omega is a sum of
positive terms and nothing is divided by a pivot, so a zero pivot (the shift being an
eigenvalue of a leading block) needs no special case; (num, den, Omega) are rescaled by powers of two when
both pivots get small.  Should anything still leave the floating-point range the block is
restored and the step redone with the original PWK recurrence (:func:`_sweep_pwk`).

Accuracy
--------
Householder reduction is backward stable and the QL sweeps and the deflation each perturb T by
O(eps ||T||), so every computed eigenvalue has an *absolute* error of a modest multiple of
eps * ||A||_2 (observed <= 5e-15 * max|lambda| against np.linalg.eigvalsh for p <= 60, see
tests/test_fast_eig.py).  Eigenvalues much smaller than ||A||, e.g. the rounding-level ones of
a rank-deficient PSD matrix, are accurate only to that absolute level, as with LAPACK; that is
what the rank test (lambda > 1e-8 lambda_max) needs.

Timing: ``python -m lhl_mujoco.backends.fast_eig`` (see the end of this file).
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

_EPS = 2.0 ** -53            # LAPACK dlamch('E')
_MAXIT = 30                  # dsterf: at most 30 * p QL sweeps in all
_BIG = 2.0 ** 200            # the fast sweep rescales (num, den) by _BIG when both are below _SMALL
_SMALL = 2.0 ** -200
_BIG2 = _BIG * _BIG
_SMALL2 = _SMALL * _SMALL
_GUARD = 2.0 ** 400          # ... and hands the sweep to the plain PWK recurrence above this
_U = np.uint64               # unsigned indices: numba emits no negative-index wraparound for them

_J = dict(cache=True, nogil=True, error_model="numpy")

# ---------------------------------------------------------------------------------------------
# explicit-SIMD kernels: numba intrinsics emitting LLVM IR on <8 x double> vectors (zmm).
# Offsets are element indices into one float64 work array; blocks are 8 doubles.
# ---------------------------------------------------------------------------------------------
_F64 = ir.DoubleType()
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_VW = 8                      # doubles per vector
_VT = ir.VectorType(_F64, _VW)
_VI = ir.VectorType(_I64, _VW)
_FL = ("contract",)          # lets LLVM fuse a multiply and an add into an FMA
_ZERO = ir.Constant(_VT, [0.0] * _VW)


def _base(context, builder, aty, aval):
    return context.make_array(aty)(context, builder, aval).data


def _ptr(builder, base, idx):
    return builder.gep(base, [idx], inbounds=True)


def _vload(builder, base, idx):
    return builder.load(builder.bitcast(_ptr(builder, base, idx), _VT.as_pointer()), align=8)


def _vstore(builder, val, base, idx):
    builder.store(val, builder.bitcast(_ptr(builder, base, idx), _VT.as_pointer()), align=8)


def _shuf(builder, a, b, idx):
    return builder.shuffle_vector(a, b, ir.Constant(ir.VectorType(_I32, len(idx)), list(idx)))


def _splat(builder, x, vt=_VT):
    v = builder.insert_element(ir.Constant(vt, ir.Undefined), x, ir.Constant(_I32, 0))
    return _shuf(builder, v, ir.Constant(vt, ir.Undefined), [0] * _VW)


def _fma(builder, a, b, c):
    return builder.fadd(builder.fmul(a, b, flags=_FL), c, flags=_FL)


def _halve(builder, v):
    """lo + hi of a vector: half its width."""
    n = v.type.count // 2
    return builder.fadd(_shuf(builder, v, v, range(n)), _shuf(builder, v, v, range(n, 2 * n)))


def _hsum(builder, v):
    while v.type.count > 1:
        v = _halve(builder, v)
    return builder.extract_element(v, ir.Constant(_I32, 0))


def _treduce(builder, vs):
    """[sum(vs[0]), .., sum(vs[R-1])] as one R-vector, R = len(vs) a power of two <= 8: a
    transpose-and-add tree (log2 R shuffle-add levels, then halvings down to width R)."""
    vs = list(vs)
    g = 1
    while len(vs) > 1:
        nxt = []
        for a, b in zip(vs[0::2], vs[1::2]):
            xi = []
            yi = []
            for c in range(0, _VW, 2 * g):
                xi += list(range(c, c + g)) + list(range(_VW + c, _VW + c + g))
                yi += list(range(c + g, c + 2 * g)) + list(range(_VW + c + g, _VW + c + 2 * g))
            nxt.append(builder.fadd(_shuf(builder, a, b, xi), _shuf(builder, a, b, yi)))
        vs = nxt
        g *= 2
    v = vs[0]
    while v.type.count > g:
        v = _halve(builder, v)
    return v


def _lanes(builder, o):
    """The element indices o .. o+7 of a vector, as an integer vector."""
    return builder.add(_splat(builder, o, _VI), ir.Constant(_VI, list(range(_VW))))


def _make_updot(nrows):
    """Kernel (w, j, ld, vo, qo, uo, po, nb) -> float: for the rows r = j .. j+nrows-1 of W
    (row r at w[r*ld:]), over the columns k < 8 nb,
        W[r, k] -= v[r] q[k] + q[r] v[k]         (the rank-2 update of one Householder step)
        p[r] = sum_k W[r, k] u[k]                 (the next step's W u, on the updated rows)
    with v, q, u, p = w[vo:], w[qo:], w[uo:], w[po:]; returns sum_r p[r] u[r]."""

    @intrinsic
    def kernel(typingctx, w, j, ld, vo, qo, uo, po, nb):
        sig = types.float64(w, j, ld, vo, qo, uo, po, nb)

        def codegen(context, builder, signature, args):
            wv, j, ld, vo, qo, uo, po, nb = args
            base = _base(context, builder, signature.args[0], wv)
            rows = []
            for s in range(nrows):
                js = builder.add(j, ir.Constant(_I64, s))
                vk = builder.load(_ptr(builder, base, builder.add(vo, js)))
                qk = builder.load(_ptr(builder, base, builder.add(qo, js)))
                rows.append((builder.mul(js, ld), _splat(builder, builder.fneg(vk)), _splat(builder, builder.fneg(qk))))
            accs = [cgutils.alloca_once_value(builder, _ZERO) for _ in range(nrows)]
            with cgutils.for_range(builder, nb) as loop:
                o = builder.mul(loop.index, ir.Constant(_I64, _VW))
                qv = _vload(builder, base, builder.add(qo, o))
                vv = _vload(builder, base, builder.add(vo, o))
                uv = _vload(builder, base, builder.add(uo, o))
                for s, (r, nvk, nqk) in enumerate(rows):
                    iw = builder.add(r, o)
                    a = _fma(builder, nqk, vv, _fma(builder, nvk, qv, _vload(builder, base, iw)))
                    _vstore(builder, a, base, iw)
                    builder.store(_fma(builder, a, uv, builder.load(accs[s])), accs[s])
            tots = [builder.load(a) for a in accs]
            pj = _ptr(builder, base, builder.add(po, j))
            uj = _ptr(builder, base, builder.add(uo, j))
            if nrows == 1:
                sv = _hsum(builder, tots[0])
                builder.store(sv, pj)
                return builder.fmul(sv, builder.load(uj))
            vt = ir.VectorType(_F64, nrows)
            sv = _treduce(builder, tots)
            builder.store(sv, builder.bitcast(pj, vt.as_pointer()), align=8)
            return _hsum(builder, builder.fmul(sv, builder.load(builder.bitcast(uj, vt.as_pointer()), align=8)))

        return sig, codegen

    return kernel


_updot8 = _make_updot(8)
_updot4 = _make_updot(4)
_updot1 = _make_updot(1)


@intrinsic
def _vstep(typingctx, w, ri, vo, qo, po, tau, kk, m, nb):
    """q = tau p - kk v on [0, m) and 0 above (stored to w[qo:]), then the rank-2 update of row
    m-1 of W (at w[ri:]) with (v, q).  Returns (sum_{k < m-2} W[m-1, k]^2, W[m-1, m-2],
    W[m-1, m-1]) of the updated row: the next Householder step's sigma^2, alpha and d[m-1]."""
    sig = types.UniTuple(types.float64, 3)(w, ri, vo, qo, po, tau, kk, m, nb)

    def codegen(context, builder, signature, args):
        wv, ri, vo, qo, po, tau, kk, m, nb = args
        base = _base(context, builder, signature.args[0], wv)
        m1 = builder.sub(m, ir.Constant(_I64, 1))
        m2 = builder.sub(m, ir.Constant(_I64, 2))
        vk = builder.load(_ptr(builder, base, builder.add(vo, m1)))
        pk = builder.load(_ptr(builder, base, builder.add(po, m1)))
        qk = builder.fsub(builder.fmul(tau, pk), builder.fmul(kk, vk))
        nvk = _splat(builder, builder.fneg(vk))
        nqk = _splat(builder, builder.fneg(qk))
        st = _splat(builder, tau)
        sk = _splat(builder, builder.fneg(kk))
        sm, sm1, sm2 = (_splat(builder, x, _VI) for x in (m, m1, m2))
        acc = [cgutils.alloca_once_value(builder, _ZERO) for _ in range(3)]
        with cgutils.for_range(builder, nb) as loop:
            o = builder.mul(loop.index, ir.Constant(_I64, _VW))
            k = _lanes(builder, o)
            vv = _vload(builder, base, builder.add(vo, o))
            q = _fma(builder, sk, vv, builder.fmul(st, _vload(builder, base, builder.add(po, o))))
            q = builder.select(builder.icmp_signed("<", k, sm), q, _ZERO)
            _vstore(builder, q, base, builder.add(qo, o))
            iw = builder.add(ri, o)
            a = _fma(builder, nqk, vv, _fma(builder, nvk, q, _vload(builder, base, iw)))
            _vstore(builder, a, base, iw)
            x = builder.select(builder.icmp_signed("<", k, sm2), a, _ZERO)
            builder.store(_fma(builder, x, x, builder.load(acc[0])), acc[0])
            builder.store(builder.fadd(builder.load(acc[1]), builder.select(builder.icmp_signed("==", k, sm2), a, _ZERO)),
                          acc[1])
            builder.store(builder.fadd(builder.load(acc[2]), builder.select(builder.icmp_signed("==", k, sm1), a, _ZERO)),
                          acc[2])
        out = [_hsum(builder, builder.load(a)) for a in acc]
        return context.make_tuple(builder, signature.return_type, out)

    return sig, codegen


@intrinsic
def _vnorm2m(typingctx, w, xo, m, nb):
    """sum_{k < m} w[xo + k]^2 (blocks k < 8 nb are read, lanes k >= m masked off)."""
    sig = types.float64(w, xo, m, nb)

    def codegen(context, builder, signature, args):
        wv, xo, m, nb = args
        base = _base(context, builder, signature.args[0], wv)
        sm = _splat(builder, m, _VI)
        acc = cgutils.alloca_once_value(builder, _ZERO)
        with cgutils.for_range(builder, nb) as loop:
            o = builder.mul(loop.index, ir.Constant(_I64, _VW))
            x = _vload(builder, base, builder.add(xo, o))
            x = builder.select(builder.icmp_signed("<", _lanes(builder, o), sm), x, _ZERO)
            builder.store(_fma(builder, x, x, builder.load(acc)), acc)
        return _hsum(builder, builder.load(acc))

    return sig, codegen


@intrinsic
def _vhouse(typingctx, w, xo, m, uo, last, nb):
    """u[k] = x[k] for k < m, u[m] = last, u[k] = 0 above (u = w[uo:], x = w[xo:], k < 8 nb)."""
    sig = types.void(w, xo, m, uo, last, nb)

    def codegen(context, builder, signature, args):
        wv, xo, m, uo, last, nb = args
        base = _base(context, builder, signature.args[0], wv)
        sm = _splat(builder, m, _VI)
        sl = _splat(builder, last)
        with cgutils.for_range(builder, nb) as loop:
            o = builder.mul(loop.index, ir.Constant(_I64, _VW))
            k = _lanes(builder, o)
            x = builder.select(builder.icmp_signed("<", k, sm), _vload(builder, base, builder.add(xo, o)), _ZERO)
            x = builder.select(builder.icmp_signed("==", k, sm), sl, x)
            _vstore(builder, x, base, builder.add(uo, o))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _vscale(typingctx, w, s, nb):
    """w[k] *= s for k < 8 nb."""
    sig = types.void(w, s, nb)

    def codegen(context, builder, signature, args):
        wv, s, nb = args
        base = _base(context, builder, signature.args[0], wv)
        ss = _splat(builder, s)
        with cgutils.for_range(builder, nb) as loop:
            o = builder.mul(loop.index, ir.Constant(_I64, _VW))
            _vstore(builder, builder.fmul(ss, _vload(builder, base, o)), base, o)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _vzero(typingctx, w, nb):
    """w[k] = 0 for k < 8 nb."""
    sig = types.void(w, nb)

    def codegen(context, builder, signature, args):
        wv, nb = args
        base = _base(context, builder, signature.args[0], wv)
        with cgutils.for_range(builder, nb) as loop:
            _vstore(builder, _ZERO, base, builder.mul(loop.index, ir.Constant(_I64, _VW)))
        return context.get_dummy_value()

    return sig, codegen


def _transpose8(builder, rows):
    """8x8 transpose of 8 row vectors: 3 stages of 8 shuffles, each swapping the off-diagonal
    g x g sub-blocks of every 2g x 2g block (g = 1, 2, 4)."""
    rows = list(rows)
    g = 1
    while g < 8:
        out = list(rows)
        lo = [c if not (c & g) else 8 + c - g for c in range(8)]
        hi = [c + g if not (c & g) else 8 + c for c in range(8)]
        for i in range(8):
            if not i & g:
                out[i] = _shuf(builder, rows[i], rows[i + g], lo)
                out[i + g] = _shuf(builder, rows[i], rows[i + g], hi)
        rows = out
        g *= 2
    return rows


@intrinsic
def _vsymfill(typingctx, w, ld, nblk):
    """Mirror the lower triangle of the (8 nblk) x (8 nblk) matrix W = w[:ld*ld] (row-major,
    leading dimension ld) into its upper triangle, by 8x8 tiles."""
    sig = types.void(w, ld, nblk)

    def codegen(context, builder, signature, args):
        wv, ld, nblk = args
        base = _base(context, builder, signature.args[0], wv)
        c8 = ir.Constant(_I64, 8)
        pty = _VT.as_pointer()

        def tile(br, bc):
            r0 = builder.mul(br, c8)
            c0 = builder.mul(bc, c8)
            return [builder.bitcast(_ptr(builder, base, builder.add(builder.mul(builder.add(r0, ir.Constant(_I64, k)), ld), c0)),
                                    pty) for k in range(8)]

        with cgutils.for_range(builder, nblk) as outer:
            br = outer.index
            with cgutils.for_range(builder, br) as inner:        # tile (br, bc), bc < br -> (bc, br)
                t = _transpose8(builder, [builder.load(q, align=8) for q in tile(br, inner.index)])
                for q, v in zip(tile(inner.index, br), t):
                    builder.store(v, q, align=8)
            diag = tile(br, br)                                   # diagonal tile: upper from lower
            rows = [builder.load(q, align=8) for q in diag]
            t = _transpose8(builder, rows)
            lane = ir.Constant(_VI, list(range(8)))
            for k in range(8):
                keep = builder.icmp_signed("<=", lane, ir.Constant(_VI, [k] * 8))
                builder.store(builder.select(keep, rows[k], t[k]), diag[k], align=8)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _vmaxchk(typingctx, w, nb):
    """(max_k |w[k]|, sum_k w[k] * 0) over k < 8 nb (nb even); the second is NaN iff some w[k]
    is not finite."""
    sig = types.UniTuple(types.float64, 2)(w, nb)

    def codegen(context, builder, signature, args):
        wv, nb = args
        base = _base(context, builder, signature.args[0], wv)
        fabs = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VT, [_VT]), "llvm.fabs.v8f64")
        mx = [cgutils.alloca_once_value(builder, _ZERO) for _ in range(2)]
        ck = [cgutils.alloca_once_value(builder, _ZERO) for _ in range(2)]

        def vmax(a, b):
            return builder.select(builder.fcmp_ordered(">", a, b), a, b)

        with cgutils.for_range(builder, builder.ashr(nb, ir.Constant(_I64, 1))) as loop:
            o0 = builder.mul(loop.index, ir.Constant(_I64, 2 * _VW))
            for h in range(2):
                x = _vload(builder, base, builder.add(o0, ir.Constant(_I64, h * _VW)))
                builder.store(vmax(builder.call(fabs, [x]), builder.load(mx[h])), mx[h])
                builder.store(builder.fadd(builder.load(ck[h]), builder.fmul(x, _ZERO)), ck[h])
        m = vmax(builder.load(mx[0]), builder.load(mx[1]))
        while m.type.count > 1:
            n = m.type.count // 2
            m = vmax(_shuf(builder, m, m, range(n)), _shuf(builder, m, m, range(n, 2 * n)))
        c = _hsum(builder, builder.fadd(builder.load(ck[0]), builder.load(ck[1])))
        return context.make_tuple(builder, signature.return_type, [builder.extract_element(m, ir.Constant(_I32, 0)), c])

    return sig, codegen


@intrinsic
def _sfma(typingctx, a, b, c):
    """a * b + c as one fused multiply-add (llvm.fma; LLVM does not contract a product that has
    another use, which would put a separate multiply and add on a loop-carried chain)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        f = builder.module.declare_intrinsic("llvm.fma", [_F64], ir.FunctionType(_F64, [_F64, _F64, _F64]))
        return builder.call(f, args)

    return sig, codegen


# ---------------------------------------------------------------------------------------------
# work array layout (element offsets from the 64-byte aligned start):
#   W  [0, ld*ld)                 the matrix, row-major, leading dimension ld = roundup(p, 8)
#   va, vb, q, p  4 vectors of ld  Householder vectors (two, alternating), q, W u
#   d, e, save    p, p, 2p         the tridiagonal and the QL sweep's backup
# ---------------------------------------------------------------------------------------------
@njit(**_J)
def _work_size(p):
    ld = (p + 7) // 8 * 8
    return ld * ld + 4 * ld + 4 * p + 8   # + 8: room to align the start to 64 bytes


def eig_work_size(p: int) -> int:
    """Length of the float64 scratch array :func:`eigvalsh_inplace` needs for a (p, p) matrix."""
    return int(_work_size(int(p)))


# ---------------------------------------------------------------------------------------------
# Householder tridiagonalisation
# ---------------------------------------------------------------------------------------------
@njit(**_J)
def _pass(w, rows, ld, vo, qo, uo, po, nb):
    """Rows 0 .. rows-1: rank-2 update with (v, q) and p = W_new u (see _make_updot); returns
    p.u over those rows."""
    pv = 0.0
    j = 0
    while j + 8 <= rows:
        pv += _updot8(w, j, ld, vo, qo, uo, po, nb)
        j += 8
    if j + 4 <= rows:
        pv += _updot4(w, j, ld, vo, qo, uo, po, nb)
        j += 4
    while j < rows:
        pv += _updot1(w, j, ld, vo, qo, uo, po, nb)
        j += 1
    return pv


@njit(**_J)
def _tau_beta(sigma2, alpha):
    """dlarfg for x = (.., alpha), sigma2 = the sum of the other squares > 0: (tau, beta) with
    (I - tau u u^T) x = beta e_last, u = x with its last entry alpha - beta."""
    nrm = math.sqrt(alpha * alpha + sigma2)
    return 1.0 / (nrm * (nrm + abs(alpha))), -math.copysign(nrm, alpha)


@njit(**_J)
def _tridiag(w, n, ld, d, e):
    """Householder reduction of the symmetric W = w[:ld*ld] (row-major, leading dimension ld,
    both triangles, finite padding) to tridiagonal form (d, e[:n-1]), eigenvalue-only, in
    EISPACK tred1 order (row n-1 first): step i takes u from row i of the current W
    (H = I - tau u u^T zeroes W[i, :i-1]), p = W[:i, :i] u, q = tau p - (tau/2)(tau p.u) u and
    W[:i, :i] -= u q^T + q u^T.  Row i-1 is updated first (:func:`_vstep`, it gives the next u);
    the rest of the update and the next step's W u are one sweep (:func:`_pass`).  Columns
    beyond the active block carry finite garbage that the zero tails of u, q keep inert."""
    if n == 1:
        d[0] = w[0]
        return
    va = ld * ld
    vb = va + ld
    qo = vb + ld
    po = qo + ld
    for k in range(4 * ld):
        w[_U(va + k)] = 0.0
    i = n - 1
    ri = i * ld
    d[i] = w[_U(ri + i)]
    alpha = w[_U(ri + i - 1)]
    if i == 1:
        e[0] = alpha
        d[0] = w[0]
        return
    sigma2 = _vnorm2m(w, ri, i - 1, (i + 6) >> 3)
    tau = 0.0
    beta = alpha
    if sigma2 != 0.0:
        tau, beta = _tau_beta(sigma2, alpha)
    _vhouse(w, ri, i - 1, va, alpha - beta, ld >> 3)
    e[i - 1] = beta
    vo = va
    un = vb
    # the first product W u (the "previous" v = q = 0 buffer: the update is the identity)
    pv = _pass(w, i, ld, qo, qo, vo, po, (i + 7) >> 3)
    while True:
        nb = (i + 7) >> 3
        i1 = i - 1
        ri = i1 * ld
        sigma2, alpha, diag = _vstep(w, ri, vo, qo, po, tau, 0.5 * tau * (tau * pv), i, nb)
        d[i1] = diag
        if i1 == 1:
            e[0] = alpha
            d[0] = w[0] - 2.0 * (w[_U(vo)] * w[_U(qo)])
            return
        tau = 0.0
        beta = alpha
        if sigma2 != 0.0:
            tau, beta = _tau_beta(sigma2, alpha)
        _vhouse(w, ri, i1 - 1, un, alpha - beta, ld >> 3)
        e[i1 - 1] = beta
        pv = _pass(w, i1, ld, vo, qo, un, po, nb)
        i = i1
        vo, un = un, vo


# ---------------------------------------------------------------------------------------------
# tridiagonal QL (dsterf)
# ---------------------------------------------------------------------------------------------
@njit(**_J)
def _lae2(a, b, c):
    """LAPACK dlae2: eigenvalues (rt1, rt2), |rt1| >= |rt2|, of [[a, b], [b, c]]."""
    sm = a + c
    adf = abs(a - c)
    ab = abs(b + b)
    if abs(a) > abs(c):
        acmx = a
        acmn = c
    else:
        acmx = c
        acmn = a
    if adf > ab:
        rt = adf * math.sqrt(1.0 + (ab / adf) ** 2)
    elif adf < ab:
        rt = ab * math.sqrt(1.0 + (adf / ab) ** 2)
    else:
        rt = ab * math.sqrt(2.0)
    if sm < 0.0:
        rt1 = 0.5 * (sm - rt)
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    elif sm > 0.0:
        rt1 = 0.5 * (sm + rt)
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    else:
        rt1 = 0.5 * rt
        rt2 = -0.5 * rt
    return rt1, rt2


@njit(**_J)
def _sweep_pwk(d, e, l, m, sigma):
    """One root-free implicit QL sweep (Pal-Walker-Kahan, LAPACK dsterf's inner loop) on the
    block l..m of (d, e), e holding the squared off-diagonal, with shift sigma."""
    c = 1.0
    s = 0.0
    gamma = d[_U(m)] - sigma
    p = gamma * gamma
    for i in range(m - 1, l - 1, -1):
        ii = _U(i)
        bb = e[ii]
        r = p + bb
        if i != m - 1:
            e[ii + _U(1)] = s * r
        oldc = c
        c = p / r
        s = bb / r
        oldgam = gamma
        alpha = d[ii]
        gamma = c * (alpha - sigma) - s * oldgam
        d[ii + _U(1)] = oldgam + (alpha - gamma)
        if c != 0.0:
            p = (gamma * gamma) / c
        else:
            p = oldc * bb
    e[_U(l)] = s * p
    d[_U(l)] = sigma + gamma


@njit(fastmath={"contract"}, inline="always", **_J)
def _qlstep(d, e, sv, n, i, sigma, tol, num, den, om, iom, bomp, gam, mnew):
    """One step (index i) of :func:`_sweep_fast` after its first; returns the new state."""
    ii = _U(i)
    bb = e[ii]
    a = d[ii]
    sv[ii] = a
    sv[ii + _U(n)] = bb
    nn = _sfma(a - sigma, num, -(bb * den))
    den = num
    num = nn
    bom = bb * om
    om = _sfma(bb, om, den * den)
    iomp = iom
    iom = 1.0 / om
    gn = (num * den) * iom                     # gamma_k
    eo = (bomp * iomp) * (om * iomp)           # s_{k-1} r_k
    e[ii + _U(1)] = eo
    if eo <= tol:
        mnew = i + 1
    d[ii + _U(1)] = gam + (a - gn)
    return num, den, om, iom, bom, gn, mnew


@njit(fastmath={"contract"}, **_J)
def _sweep_fast(d, e, sv, n, l, m, sigma, tol):
    """The QL sweep of :func:`_sweep_pwk` in the (num, den, Omega) form of the module docstring.
    Copies the input d[l..m], e[l..m-1] to sv[l..m], sv[n+l..n+m-1] on the way and returns the
    first i in [l, m) whose new e[i] <= tol (m if none), or -1 if an intermediate left the
    floating-point range (d, e are then garbage: the caller restores them from sv and reruns
    the step with :func:`_sweep_pwk`)."""
    dm = d[_U(m)]
    sv[_U(m)] = dm
    g = dm - sigma
    # step 0 (index m-1), from num_{-1} = g, den_{-1} = 1, Omega_{-1} = 1
    i = m - 1
    bb = e[_U(i)]
    a = d[_U(i)]
    sv[_U(i)] = a
    sv[_U(n + i)] = bb
    num = _sfma(a - sigma, g, -bb)
    den = g
    om = _sfma(bb, 1.0, g * g)
    iom = 1.0 / om
    bomp = bb                        # e_k^2 Omega_{k-1}
    gam = (num * den) * iom
    d[_U(m)] = g + (a - gam)
    mnew = m
    i -= 1
    while i >= l + 1:                # two steps per rescaling test
        num, den, om, iom, bomp, gam, mnew = _qlstep(d, e, sv, n, i, sigma, tol, num, den, om, iom, bomp, gam, mnew)
        num, den, om, iom, bomp, gam, mnew = _qlstep(d, e, sv, n, i - 1, sigma, tol, num, den, om, iom, bomp, gam,
                                                     mnew)
        i -= 2
        if abs(num) < _SMALL:
            if abs(den) < _SMALL:
                num *= _BIG
                den *= _BIG
                om *= _BIG2
                iom *= _SMALL2
                bomp *= _BIG2
    if i == l:
        num, den, om, iom, bomp, gam, mnew = _qlstep(d, e, sv, n, i, sigma, tol, num, den, om, iom, bomp, gam, mnew)
    eo = (bomp * iom) * ((num * iom) * num)    # s_K p_{K+1}
    e[_U(l)] = eo
    d[_U(l)] = sigma + gam
    if eo <= tol:
        mnew = l
    # NaN or Inf anywhere reaches num or Omega (both chains), so this catches every failure
    if not (abs(num) + om < _GUARD):
        return -1
    return mnew


@njit(**_J)
def _scan(e, ll, lend, tol):
    """First m in [ll, lend) with e[m] <= tol, else lend."""
    m = ll
    while m < lend:
        if e[_U(m)] <= tol:
            return m
        m += 1
    return lend


@njit(**_J)
def _reverse(x, i, j):
    while i < j:
        t = x[_U(i)]
        x[_U(i)] = x[_U(j)]
        x[_U(j)] = t
        i += 1
        j -= 1


@njit(**_J)
def _ql(d, e, n, save):
    """Eigenvalues of the symmetric tridiagonal (d, e[:n-1]) into d (unsorted): LAPACK dsterf's
    driver (splitting, per-block scaling, QL or QR end by the smaller |d|, QR done as QL on the
    reversed block, dlae2 for 2x2 blocks) with the absolute deflation test |e_i| <= eps ||T||.
    Returns 0, or the number of unconverged e after 30 n sweeps (dsterf's info)."""
    nmaxit = n * _MAXIT
    jtot = 0
    tnorm = 0.0
    for i in range(n):
        tnorm = max(tnorm, abs(d[_U(i)]))
    for i in range(n - 1):
        tnorm = max(tnorm, abs(e[_U(i)]))
    atol = _EPS * tnorm
    l1 = 0
    while l1 < n:
        if l1 > 0:
            e[l1 - 1] = 0.0
        m = l1
        while m < n - 1:
            if abs(e[_U(m)]) <= atol:
                e[_U(m)] = 0.0
                break
            m += 1
        l = l1
        lend = m
        l1 = m + 1
        if lend == l:
            continue
        # scale the block by a power of two so that max(|d|, |e|) is in [0.5, 1); square e
        anorm = 0.0
        for i in range(l, lend + 1):
            anorm = max(anorm, abs(d[_U(i)]))
        for i in range(l, lend):
            anorm = max(anorm, abs(e[_U(i)]))
        if anorm < 2.0 ** -900:
            continue      # eigenvalues = d to within 2 anorm, far below eps ||T||
        ex = math.frexp(anorm)[1]
        sc = math.ldexp(1.0, -ex)
        for i in range(l, lend + 1):
            d[_U(i)] *= sc
        for i in range(l, lend):
            x = e[_U(i)] * sc
            e[_U(i)] = x * x
        tol = (atol * sc) * (atol * sc)
        if abs(d[_U(lend)]) < abs(d[_U(l)]):
            _reverse(d, l, lend)
            _reverse(e, l, lend - 1)
        ll = l
        m = _scan(e, ll, lend, tol)
        while True:
            if m == ll:                               # d[ll] has converged
                ll += 1
                if ll > lend:
                    break
                m = _scan(e, ll, lend, tol)
                continue
            if m == ll + 1:                           # a 2x2 block
                rt1, rt2 = _lae2(d[_U(ll)], math.sqrt(e[_U(ll)]), d[_U(ll + 1)])
                d[_U(ll)] = rt1
                d[_U(ll + 1)] = rt2
                e[_U(ll)] = 0.0
                ll += 2
                if ll > lend:
                    break
                m = _scan(e, ll, lend, tol)
                continue
            if jtot == nmaxit:
                break
            jtot += 1
            # Wilkinson shift from the leading 2x2 (dsterf's, with one square root)
            p = d[_U(ll)]
            bb = e[_U(ll)]
            dl = 0.5 * (d[_U(ll + 1)] - p)
            sigma = p - bb / (dl + math.copysign(math.sqrt(dl * dl + bb), dl))
            mnew = _sweep_fast(d, e, save, n, ll, m, sigma, tol)
            if mnew >= 0:
                if mnew < m:
                    e[_U(mnew)] = 0.0
                m = mnew
            else:
                for i in range(ll, m):
                    d[_U(i)] = save[_U(i)]
                    e[_U(i)] = save[_U(n + i)]
                d[_U(m)] = save[_U(m)]
                _sweep_pwk(d, e, ll, m, sigma)
                m = _scan(e, ll, lend, tol)
        inv = math.ldexp(1.0, ex)
        for i in range(l, lend + 1):
            d[_U(i)] *= inv
        if jtot == nmaxit:
            break
    info = 0
    if jtot == nmaxit:
        for i in range(n - 1):
            if e[i] != 0.0:
                info += 1
    return info


# ---------------------------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------------------------
@njit(**_J)
def eigvalsh_inplace(A, w, work):
    """Eigenvalues of the symmetric A (p, p), ascending, into w[:p]; only the lower triangle of
    A is read (A itself is not modified).  work: float64 scratch of length >= eig_work_size(p)
    (contents ignored and overwritten).  No allocation.  Returns 0 on success; -1 if the lower
    triangle of A has a NaN or Inf; -2 if the shapes do not fit; > 0 (dsterf's info) if the QL
    iteration did not converge.  w is unspecified unless 0 is returned."""
    n = A.shape[0]
    if A.shape[1] != n or w.shape[0] < n or work.shape[0] < _work_size(n):
        return -2
    if n == 0:
        return 0
    ld = (n + 7) // 8 * 8
    wk = work[(-work.ctypes.data & 63) >> 3:]      # 64-byte aligned rows for the vector kernels
    nbw = (ld * ld) >> 3
    _vzero(wk, nbw)
    for i in range(n):
        ri = i * ld
        for j in range(i + 1):
            wk[_U(ri + j)] = A[i, j]
    _vsymfill(wk, ld, ld >> 3)
    amax, chk = _vmaxchk(wk, nbw)
    if chk != 0.0:
        return -1
    if amax == 0.0:
        for i in range(n):
            w[i] = 0.0
        return 0
    # scale by a power of two (exact) so that max |a_ij| is in [0.5, 1)
    ex = math.frexp(amax)[1]
    e1 = -ex if abs(ex) < 1000 else -ex // 2      # two factors when 2^-ex is not a normal number
    e2 = -ex - e1
    _vscale(wk, math.ldexp(1.0, e1), nbw)
    if e2 != 0:
        _vscale(wk, math.ldexp(1.0, e2), nbw)
    o = ld * ld + 4 * ld
    d = wk[o:o + n]
    e = wk[o + n:o + 2 * n]
    save = wk[o + 2 * n:o + 4 * n]
    _tridiag(wk, n, ld, d, e)
    info = _ql(d, e, n, save)
    if info != 0:
        return info
    for i in range(1, n):
        x = d[i]
        j = i - 1
        while j >= 0 and d[j] > x:
            d[j + 1] = d[j]
            j -= 1
        d[j + 1] = x
    r1 = math.ldexp(1.0, -e1)
    r2 = math.ldexp(1.0, -e2)
    for i in range(n):
        w[i] = (d[i] * r1) * r2
    return 0


# ---------------------------------------------------------------------------------------------
# timing: python -m lhl_mujoco.backends.fast_eig
# ---------------------------------------------------------------------------------------------
def replay_matrix(K=300, rho=0.995, noise=1e-3, seed=0):
    """A realistic S_phiphi / n_eff (PSD, ill-conditioned): the forgetting-weighted sum of
    phi phi^T over K samples, phi the 45 quadratic monomials (upper triangle of z z^T,
    z = [x, 1]) of x in R^8 on a sinusoidal two-link trajectory (angles, velocities and their
    references; frequencies, phases and amplitudes drawn from ``seed``) plus small noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(K) * 0.01
    f = rng.uniform(0.3, 1.0, 2)
    ph = rng.uniform(0, np.pi, 2)
    a = rng.uniform(0.2, 0.8, 2)
    q = a * np.sin(2 * np.pi * f * t[:, None] + ph)
    dq = a * 2 * np.pi * f * np.cos(2 * np.pi * f * t[:, None] + ph)
    x = np.hstack([q, dq, q, dq])
    x[:, :4] += noise * rng.standard_normal((K, 4))
    z = np.hstack([x, np.ones((K, 1))])
    iu = np.triu_indices(9)
    S = np.zeros((45, 45))
    n_eff = 0.0
    for k in range(K):
        phi = np.outer(z[k], z[k])[iu]
        S = rho * S + np.outer(phi, phi)
        n_eff = rho * n_eff + 1.0
    return S / n_eff


@njit(cache=True)
def _time_loop(A, w, work, reps):
    info = 0
    for _ in range(reps):
        info |= eigvalsh_inplace(A, w, work)
    return info


def _bench(A, reps=500, trials=40):
    """(us per call of eigvalsh_inplace in an njit loop, us per np.linalg.eigvalsh call, max
    relative difference): best of `trials` runs of `reps` calls each, after warm-up."""
    p = A.shape[0]
    w = np.empty(p)
    work = np.empty(eig_work_size(p))
    assert _time_loop(A, w, work, 1) == 0
    ours = min(_timed(lambda: _time_loop(A, w, work, reps)) for _ in range(trials)) / reps
    lapack = min(_timed(lambda: [np.linalg.eigvalsh(A) for _ in range(reps)]) for _ in range(trials)) / reps
    err = np.max(np.abs(w - np.linalg.eigvalsh(A))) / np.max(np.abs(np.linalg.eigvalsh(A)))
    return ours * 1e6, lapack * 1e6, err


def _timed(f):
    import time

    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


if __name__ == "__main__":
    rng = np.random.default_rng(1)
    X = rng.standard_normal((45, 45))
    Y = rng.standard_normal((45, 10))
    for name, A in (("replay S_phiphi / n_eff, 45x45", replay_matrix()),
                    ("random symmetric indefinite, 45x45", X + X.T),
                    ("random PSD rank 10, 45x45", Y @ Y.T)):
        ours, lapack, err = _bench(A)
        print(f"{name:36s} eigvalsh_inplace {ours:6.2f} us/call   np.linalg.eigvalsh {lapack:6.2f} us/call "
              f"(x{lapack / ours:.1f})   max|dlambda|/max|lambda| {err:.1e}")
