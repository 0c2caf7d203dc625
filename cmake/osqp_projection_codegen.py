#!/usr/bin/env python3
"""Build-time generator of the native safety projection's embedded OSQP workspaces.

Run by CMake (see CMakeLists.txt, "Embedded OSQP"); writes into the build folder only.
For every row capacity ``M`` given, it sets up exactly the QP that
:class:`cdhssrl.safety.SafetyProjector` sets up for ``max_rows = M`` (variables
``(a_v, a_omega, s_1..s_M)``, ``P = diag(1, 1, lambda_safe ...)``, ``A`` with the fixed
sparsity pattern, the same settings) with the installed ``osqp`` package, pushes the
same zero coefficients the Python constructor pushes, and asks OSQP's code generator
(``OSQP.codegen``, embedded mode 2: matrix values updatable, sparsity fixed) for the
workspace ``cdhqp<M>_workspace.c``. OSQP's own embedded C sources are compiled by CMake
straight from the installed package (``osqp/codegen/codegen_src``); nothing of OSQP is
copied into the repository.

The generated workspace is a set of static C objects (one solver). To give every
environment its own warm-started solver, this script appends to each workspace a table
of its objects (address, size, whether it is a struct that may hold pointers into the
others); ``cpp/src/safety_projection.cpp`` clones a workspace into one heap block and
relocates the pointers (``cdh_qp_clone``), so the layout of OSQP's structs is never
hard-coded here.

Usage: osqp_projection_codegen.py OUT_DIR M [M ...]
"""

from __future__ import annotations

import os
import re
import sys


def projection_problem(M: int):
    """The (P, q, A, l, u) SafetyProjector(max_rows=M) sets up (projection.py)."""
    import numpy as np
    import scipy.sparse as sp

    inf = 1e30
    n, m = 2 + M, 2 * M + 2
    rows0 = np.r_[np.arange(M), M]
    rows1 = np.r_[np.arange(M), M + 1]
    slack_rows = np.stack([np.arange(M), M + 2 + np.arange(M)], axis=1).ravel()
    indices = np.concatenate([rows0, rows1, slack_rows]).astype(np.int64)
    indptr = np.r_[0, M + 1, 2 * M + 2, 2 * M + 2 + 2 * np.arange(1, M + 1)].astype(np.int64)
    data = np.concatenate([np.ones(M + 1), np.ones(M + 1), np.tile([-1.0, 1.0], M)])
    Ax = data.copy()
    Ax[np.arange(M)] = 0.0
    Ax[M + 1 + np.arange(M)] = 0.0
    A = sp.csc_matrix((data, indices, indptr), shape=(m, n))
    P = sp.csc_matrix((np.r_[1.0, 1.0, np.full(M, 1.0)], np.arange(n), np.arange(n + 1)),
                      shape=(n, n))
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    l = np.r_[np.full(M, -inf), lo, np.zeros(M)]
    u = np.r_[np.full(M, inf), hi, np.zeros(M)]
    return P, np.zeros(n), A, l, u, Ax


# OSQP's Ruiz equilibration passes (projection.py _OSQP_SCALING): 0, the rows are
# normalised by the builder and P is the identity on a; scaling would redo the
# equilibration of the updated A on every projection.
SCALING = 0

_DEF = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s+(\w+)\s*(\[[^\]]*\])?\s*(=|;)")


def object_table(src: str, prefix: str, M: int) -> str:
    objs = []
    for line in src.splitlines():
        mt = _DEF.match(line)
        if mt and mt.group(2).startswith(prefix):
            objs.append((mt.group(2), mt.group(3) is None))
    if not objs or not any(name == prefix + "solver" for name, _ in objs):
        raise SystemExit(f"osqp codegen: no {prefix}solver in the generated workspace "
                         "(unexpected layout of osqp's codegen output)")
    rows = ",\n".join(f"  {{(void*)&{nm}, sizeof({nm}), {1 if st else 0}}}" for nm, st in objs)
    return (
        "\n/* ---- appended by cdhssrl's cmake/osqp_projection_codegen.py ---- */\n"
        '#include "cdh_qp_shapes.h"\n'
        f"static const cdh_qp_object {prefix}objects[] = {{\n{rows}\n}};\n"
        f"const cdh_qp_shape cdh_qp_shape_{M} = {{{M}, &{prefix}solver, {prefix}objects, "
        f"(int)(sizeof({prefix}objects) / sizeof({prefix}objects[0]))}};\n")


def main(argv: list[str]) -> int:
    if len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    out = os.path.abspath(argv[1])
    shapes = sorted({int(x) for x in argv[2:]})
    if any(M < 1 for M in shapes):
        raise SystemExit("osqp codegen: row capacities must be >= 1")
    import osqp

    os.makedirs(out, exist_ok=True)
    for M in shapes:
        P, q, A, l, u, Ax = projection_problem(M)
        s = osqp.OSQP()
        # The settings of SafetyProjector (projection.py: eps and max_iter are overridden
        # per instance like the Python one; rho, adaptive_rho and check_termination are set
        # by the native projector's constructor from ProjectorSettings, scaling is baked).
        s.setup(P, q, A, l, u, verbose=False, polishing=False, eps_abs=1e-5, eps_rel=1e-5,
                max_iter=4000, warm_starting=True, scaling=SCALING)
        s._solver.update_data_mat(P_x=None, P_i=None, A_x=Ax, A_i=None)
        prefix = f"cdhqp{M}_"
        s.codegen(out, parameters="matrices", extension_name=None, prefix=prefix,
                  include_codegen_src=False, force_rewrite=True)
        path = os.path.join(out, prefix + "workspace.c")
        with open(path) as f:
            src = f.read()
        with open(path, "a") as f:
            f.write(object_table(src, prefix, M))
        emo = os.path.join(out, "emosqp.c")
        if os.path.exists(emo):
            os.remove(emo)  # the generator's example main: not part of the core
    decl = "".join(f"extern const cdh_qp_shape cdh_qp_shape_{M};\n" for M in shapes)
    lst = ", ".join(f"&cdh_qp_shape_{M}" for M in shapes)
    with open(os.path.join(out, "cdh_qp_registry.c"), "w") as f:
        f.write('/* generated by cmake/osqp_projection_codegen.py */\n#include "cdh_qp_shapes.h"\n'
                f"{decl}const cdh_qp_shape* const cdh_qp_shapes[] = {{{lst}}};\n"
                f"const int cdh_qp_n_shapes = {len(shapes)};\n"
                f'const char* const cdh_qp_osqp_version = "{osqp.__version__}";\n')
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
