"""Write the example notebooks of ``notebooks/`` from the Python source in this file.

The notebooks are generated, not hand-edited: change the cells here and run

    .venv/bin/python scripts/make_notebooks.py            # write notebooks/*.ipynb
    .venv/bin/python scripts/make_notebooks.py --check    # fail if a notebook is out of date

They are written without outputs (``tests/test_notebooks.py`` executes them in a fresh kernel).
Each notebook is a list of cells ``("md", text)`` or ``("code", source)``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"

Cell = tuple[str, str]

# -- shared cells -------------------------------------------------------------------------------
TABLE_HELPER = '''
def markdown_table(headers, rows, digits=3):
    """A Markdown table (numbers formatted with ``digits`` significant digits)."""

    def cell(value):
        if isinstance(value, (bool, np.bool_)):
            return "yes" if value else "no"
        if isinstance(value, (float, np.floating)):
            return f"{value:.{digits}g}"
        return str(value)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return Markdown("\\n".join(lines))


def iframe(page, height=480):
    """Embed a self-contained HTML page (MeshCat static scene) in the notebook output."""
    return HTML(
        f'<div><iframe srcdoc="{html.escape(page, quote=True)}" width="100%" height="{height}" '
        'style="border:1px solid #ccc"></iframe></div>'
    )
'''

# -- notebook 01: recursive vs HQP -------------------------------------------------------------
NB01: list[Cell] = [
    (
        "md",
        r"""
# Recursive set-based task priority vs hierarchical QP

`tpqp` ships two solvers for the same input, a list of priority levels
$l_k \le A_k\,\dot q \le u_k$ (highest priority first; a row with $l = u$ is an equality task,
any other row is set-based, e.g. a velocity damper):

* **`RecursiveSolver`**: the set-based Siciliano-Slotine recursion of the paper (eq. 5),
  $$\dot q_i = \dot q_{i-1} + (J_i P_{A,i-1})^{\dagger}(\dot x_i - J_i \dot q_{i-1}),\qquad
  P_{A,i} = I - J_{A,i}^{\dagger} J_{A,i},$$
  where set-based rows start inactive and every row the prediction pushes out of its set is
  *activated* as an equality at the violated bound (the recursion is then recomputed).
* **`HQPSolver`**: a lexicographic cascade of QPs,
  $$\min_{\dot q, w}\ \|w\|^2 + \lambda^2 \|\dot q - \dot q_{k-1}\|^2\quad
  \text{s.t.}\quad l_k \le A_k \dot q + w \le u_k,\quad
  l'_j \le A_j \dot q \le u'_j\ (j<k),$$
  where inequalities are native: a row inside its set costs nothing.

This notebook runs the *same* levels through both and shows where theory says they agree
(equality levels, with or without the same damping) and where and why they differ
(activation vs the slack optimum, a velocity box, several obstacle rows in a corner,
singularities). The details are in `docs/solvers.md`.
""",
    ),
    (
        "code",
        """
%matplotlib inline
import html
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import HTML, Markdown, display

from tpqp.levels import Level
from tpqp.robot import Robot
from tpqp.solvers import HQPSolver, RecursiveSolver
"""
        + TABLE_HELPER
        + '''

def compare(levels, solvers):
    """Solve ``levels`` with each solver; a table of dq, residuals, active rows and time."""
    rows = []
    results = {}
    for label, solver in solvers.items():
        result = solver.solve(levels)
        results[label] = result
        active = [int(np.count_nonzero(report.active)) for report in result.levels]
        rows.append(
            [
                label,
                np.array2string(np.asarray(result.dq), precision=4, suppress_small=True),
                ", ".join(f"{r:.3g}" for r in result.residuals),
                str(active),
                result.status,
                f"{1e3 * result.solve_time:.2f}",
            ]
        )
    headers = ["solver", "dq", "residual per level", "active rows per level", "status", "ms"]
    display(markdown_table(headers, rows))
    return results


INF = np.inf
rec, hqp = RecursiveSolver(), HQPSolver()
robot = Robot.girona500()
print(robot)
''',
    ),
    (
        "md",
        r"""
## 1. Where they agree: equality levels on the GIRONA 500

For equality levels the recursion is exactly the least-norm lexicographic optimum, and so is
the QP cascade with $\lambda = 0$ (its final QP picks the least-norm point). With the same
damping $\lambda > 0$ both compute the damped recursion
$\dot q_k = \dot q_{k-1} + Z\delta$ with
$\delta = \arg\min \|A_k \dot q_k - b_k\|^2 + \lambda^2\|\delta\|^2$.

Stack at random GIRONA 500 configurations: 6-D tool pose (random twist), vehicle yaw rate and
arm posture (8 + 1 + 4 = 13 rows for 8 DOF: the posture gives way).
""",
    ),
    (
        "code",
        """
def girona_stack(state, rng):
    J_tool = state.frame_jacobian("tool")  # 6 x 8, LOCAL_WORLD_ALIGNED
    selector = np.eye(robot.nv)
    return [
        Level.equality(J_tool, 0.2 * rng.normal(size=6), name="pose"),
        Level.equality(selector[3:4], [0.1], name="yaw"),
        Level.equality(selector[4:], 0.1 * rng.normal(size=4), name="posture"),
    ]


def agreement(damping, cases=100, seed=0):
    rng = np.random.default_rng(seed)
    solvers = RecursiveSolver(damping=damping), HQPSolver(damping=damping)
    difference, sigma_min, times, failed = [], [], [[], []], [0, 0]
    for _ in range(cases):
        state = robot.state(robot.random_configuration(rng))
        levels = girona_stack(state, rng)
        results = [solver.solve(levels) for solver in solvers]
        if not all(result.success for result in results):
            failed = [count + (not result.success) for count, result in zip(failed, results)]
            continue
        difference.append(np.max(np.abs(results[0].dq - results[1].dq)))
        sigma_min.append(np.linalg.svd(levels[0].A, compute_uv=False)[-1])
        for column, result in zip(times, results):
            column.append(1e3 * result.solve_time)
    return np.array(difference), np.array(sigma_min), np.array(times), failed


runs = {damping: agreement(damping) for damping in (0.0, 0.1)}
rows = []
for damping, (difference, sigma_min, times, failed) in runs.items():
    rows.append([damping, len(difference), f"{failed[0]} / {failed[1]}", np.median(difference),
                 np.max(difference), np.median(times[0]), np.median(times[1])])
display(markdown_table(
    ["damping", "cases compared", "failed solves (rec / hqp)", "median of max abs(dq_rec - dq_hqp)",
     "max", "rec median ms", "hqp median ms"], rows))

fig, ax = plt.subplots(figsize=(7, 3.5))
for damping, (difference, sigma_min, _, _) in runs.items():
    ax.loglog(sigma_min, np.maximum(difference, 1e-16), "o", ms=4, label=f"damping {damping}")
ax.set_xlabel("smallest singular value of the tool Jacobian")
ax.set_ylabel("max abs(dq_rec - dq_hqp)")
ax.set_title("GIRONA 500 equality stacks: pose + yaw + posture")
ax.grid(True, which="both", alpha=0.3)
ax.legend();
""",
    ),
    (
        "md",
        r"""
The table gives the largest difference per case (median and worst over the cases). The figure
plots it against the smallest singular value $\sigma_{\min}$ of the tool Jacobian: the
undamped step grows like $1/\sigma_{\min}$ there, so that is where any difference in the two
solvers' numerical accuracy shows first (a QP solved to an accuracy $\epsilon$ on its
optimality conditions would be off by about $\epsilon/\sigma_{\min}$). The same damping on
both bounds the step: the damped recursion is what each QP stage computes. A failed solve
(`status = "failed"`, e.g. a QP backend status) is counted in the table and left out of the
figure.
""",
    ),
    (
        "md",
        r"""
## 2. Where they differ: simultaneous activation vs the slack optimum

Level 1: $\dot q_1 \le 1$ and $\dot q_1 + \dot q_2 \le 2.5$; level 2: $\dot q = (2, 1)$.
The recursion's prediction $(2, 1)$ violates **both** rows, so both are activated as
equalities: $\dot q = (1, 1.5)$. The QP optimum is $(1, 1)$: there the second row is inside
its set, and the level-2 error is smaller ($1 < 1.118$). Activation never reverses within a
solve (what guarantees termination in at most $m_{ineq} + 1$ passes).
""",
    ),
    (
        "code",
        """
toy = [
    Level(np.array([[1.0, 0.0], [1.0, 1.0]]), [-INF, -INF], [1.0, 2.5], name="set"),
    Level.equality(np.eye(2), [2.0, 1.0], name="task"),
]
toy_results = compare(toy, {"recursive": rec, "hqp": hqp})

grid = np.linspace(-0.5, 3.0, 300)
X, Y = np.meshgrid(grid, grid)
feasible = (X <= 1.0) & (X + Y <= 2.5)
fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.contourf(X, Y, feasible, levels=[0.5, 1.5], colors=["#D6EAF8"])
ax.plot([1, 1], [-0.5, 1.5], "b-", lw=1)
ax.plot([1, 3.0], [1.5, -0.5], "b-", lw=1)
ax.plot(2, 1, "k*", ms=12, label="task (2, 1) = prediction")
for (label, result), marker in zip(toy_results.items(), ("rs", "go")):
    ax.plot(*result.dq, marker, ms=9, label=f"{label} {np.round(result.dq, 3)}")
ax.set_xlabel("dq1")
ax.set_ylabel("dq2")
ax.set_title("level-1 set (blue), level-2 target (star)")
ax.legend(fontsize="small", loc="upper right")
ax.set_aspect("equal");
""",
    ),
    (
        "md",
        r"""
## 3. A velocity box on top and a lower task asking for more speed

The top level holds the GIRONA 500 velocity limits $-v_{max} \le \dot q \le v_{max}$ (8 box
rows), the pose task asks for a tool twist the box cannot deliver, the posture is last. The
recursion activates every box row the unconstrained prediction violates: those DOF are pinned
at full speed, whatever the rest of the solution turns out to be, and the pose task only uses
what is left. The QP keeps only the rows that bind at its optimum and tracks the twist better.
(This is why the controller scales the recursion's `dq` into the box instead, see
`ControllerSettings.velocity_limits`.)
""",
    ),
    (
        "code",
        """
rng = np.random.default_rng(3)
state = robot.state(robot.random_configuration(rng))
v_max = np.asarray(robot.velocity_limit)
twist = np.array([1.5, 0.5, 0.3, 0.0, 0.0, 0.2])  # [m/s, rad/s], beyond the box
box_stack = [
    Level(np.eye(robot.nv), -v_max, v_max, name="velocity box"),
    Level.equality(state.frame_jacobian("tool"), twist, name="pose"),
    Level.equality(np.eye(robot.nv)[4:], np.zeros(4), name="posture"),
]
box_results = compare(box_stack, {"recursive": rec, "hqp": hqp})

fig, axes = plt.subplots(1, 2, figsize=(11, 3.3))
dof = robot.dof_names
width = 0.38
for offset, (label, result) in zip((-width / 2, width / 2), box_results.items()):
    axes[0].bar(np.arange(robot.nv) + offset, result.dq / v_max, width, label=label)
    achieved = box_stack[1].A @ result.dq
    axes[1].bar(np.arange(6) + offset, achieved, width, label=label)
axes[0].axhline(1, color="k", lw=0.8)
axes[0].axhline(-1, color="k", lw=0.8)
axes[0].set_xticks(range(robot.nv), dof, rotation=45)
axes[0].set_title("dq / v_max (box rows at +-1)")
axes[1].plot(range(6), twist, "k_", ms=25, mew=2, label="requested")
axes[1].set_xticks(range(6), ["vx", "vy", "vz", "wx", "wy", "wz"])
axes[1].set_title("tool twist achieved")
for ax in axes:
    ax.legend(fontsize="small")
fig.tight_layout()
""",
    ),
    (
        "md",
        r"""
## 4. Several obstacle rows in a concave corner

A point robot in 2-D sits in a corner: walls at $x = 0$ and $y = 0$ (distances 0.05 m) and a
cell diagonally in the corner. Each obstacle gives a velocity damper
$-n_r^T \dot q \le \gamma\, d_r$ (do not approach faster than the gain times the distance).
The task asks to move into the corner. The prediction $(-1, -0.5)$ violates all three rows, so
the recursion activates all three as equalities of the same level: three equations for a 2-D
velocity. Their least-squares solution meets none of them exactly, and the obstacle level
ends *violated* (the robot approaches the diagonal cell faster than its damper allows) although
its set is not empty. The QP finds the point of the feasible cone closest to the task, with
only the rows that bind active. Concave corners, where several cells of the map are close at
once, are exactly where the mission's obstacle levels get several rows.
""",
    ),
    (
        "code",
        """
normals = np.array([[1.0, 0.0], [0.0, 1.0], [np.sqrt(0.5), np.sqrt(0.5)]])  # away from obstacles
damper_bounds = np.array([0.10, 0.10, 0.05])  # gain * distance [m/s]
corner = [
    Level(-normals, [-INF] * 3, damper_bounds, name="obstacles"),
    Level.equality(np.eye(2), [-1.0, -0.5], name="task"),
]
corner_results = compare(corner, {"recursive": rec, "hqp": hqp})

grid = np.linspace(-0.3, 0.3, 300)
X, Y = np.meshgrid(grid, grid)
points = np.stack([X, Y], axis=-1)
inside = np.all(points @ (-normals.T) <= damper_bounds + 1e-12, axis=-1)
fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.contourf(X, Y, inside, levels=[0.5, 1.5], colors=["#D5F5E3"])
for (label, result), marker in zip(corner_results.items(), ("rs", "go")):
    ax.plot(*result.dq, marker, ms=9, label=f"{label} {np.round(result.dq, 3)}")
ax.annotate("task (-1, -0.5)", xy=(-0.29, -0.15), xytext=(-0.05, -0.25),
            arrowprops={"arrowstyle": "->"})
ax.set_xlim(-0.3, 0.3)
ax.set_ylim(-0.3, 0.3)
ax.set_xlabel("dq_x")
ax.set_ylabel("dq_y")
ax.set_title("feasible velocities of the three dampers (green)")
ax.legend(fontsize="small")
ax.set_aspect("equal");
""",
    ),
    (
        "md",
        r"""
## 5. Singularities and damping

Near a singularity the exact solution is of size $1/\sigma$. Both solvers with $\lambda = 0$
invert a projected Jacobian with $\sigma$ down to the absolute cut-off $10^{-9}$ (steps of
about $10^{6}$ at $\sigma = 10^{-6}$); with the same damping they give the same bounded
damped-least-squares answer $\sigma/(\sigma^2 + \lambda^2)$.

A second, legitimate difference: **damping at a border**. Level 1 is $\dot q_1 \le 0.1$, level 2
asks for $\dot q = (1, 0)$, $\lambda = 0.5$. The recursion tracks the activated row by damped
least squares, which stops at $s^2/(s^2 + \lambda^2) = 0.8$ of the border (conservative); the
QP keeps a met set as a hard constraint and lets the lower task push $\dot q$ onto the border.
""",
    ),
    (
        "code",
        """
sigmas = np.logspace(-8, 0, 33)
labels = {
    "recursive": RecursiveSolver(),
    "hqp": HQPSolver(),
    "recursive, damping 0.05": RecursiveSolver(damping=0.05),
    "hqp, damping 0.05": HQPSolver(damping=0.05),
}
norms = {label: [] for label in labels}
for sigma in sigmas:
    J = np.array([[1.0, 0.0, 0.0], [1.0, sigma, 0.0]])  # rows nearly parallel
    levels = [Level.equality(J, [1.0, 1.5], name="task")]
    for label, solver in labels.items():
        norms[label].append(np.linalg.norm(solver.solve(levels).dq))
fig, ax = plt.subplots(figsize=(6.5, 3.5))
for (label, values), style in zip(norms.items(), ("-", "--", "-", ":")):
    ax.loglog(sigmas, values, style, lw=2, label=label)
ax.set_xlabel("sigma (second row = first row + sigma e2)")
ax.set_ylabel("|dq|")
ax.set_title("near-singular task: exact vs damped")
ax.grid(True, which="both", alpha=0.3)
ax.legend(fontsize="small")

border = [
    Level(np.array([[1.0, 0.0]]), [-INF], [0.1], name="set dq1 <= 0.1"),
    Level.equality(np.eye(2), [1.0, 0.0], name="task"),
]
compare(border, {"recursive, damping 0.5": RecursiveSolver(damping=0.5),
                 "hqp, damping 0.5": HQPSolver(damping=0.5)});
""",
    ),
    (
        "md",
        r"""
## 6. The controller of the BOP mission, at logged states

`simulate("bop", compare="hqp")` runs the mission with the recursive solver and, at every
state of the run, also solves the *same compiled levels* with the HQP (`dq_other` in the log).
The logged `dq` is the command after the controller's uniform scaling into the velocity box;
to compare the solvers themselves, both are wrapped below so that they record their raw
results. Levels of the default hierarchy: limits (joint-limit dampers), obstacles (sphere
dampers of the active mode), random noise, pose, posture.
""",
    ),
    (
        "code",
        """
from tpqp import simulate


class Recording:
    # Mixin: keep every SolveResult of the solver it is mixed into.
    def __init__(self, **settings):
        super().__init__(**settings)
        self.results = []

    def solve(self, levels):
        result = super().solve(levels)
        self.results.append(result)
        return result


class RecordingRecursive(Recording, RecursiveSolver):
    pass


class RecordingHQP(Recording, HQPSolver):
    pass


main, shadow = RecordingRecursive(), RecordingHQP()
started = time.perf_counter()
run = simulate("bop", solver=main, compare=shadow)
print(f"bop mission: {run.summary['steps']} steps in {time.perf_counter() - started:.1f} s wall, "
      f"all reached: {run.summary['all_reached']}, failure: {run.summary.get('failure', '')!r}")

dq_rec = np.array([result.dq for result in main.results])
dq_hqp = np.array([result.dq for result in shadow.results])
difference = np.linalg.norm(dq_rec - dq_hqp, axis=1)
both_ok = np.array([a.success and b.success for a, b in zip(main.results, shadow.results)])


def has_active_rows(result):
    return any(np.count_nonzero(report.active) for report in result.levels)


any_active = np.array([has_active_rows(a) or has_active_rows(b)
                       for a, b in zip(main.results, shadow.results)])
t = run.arrays["t"]
logged = np.linalg.norm(run.arrays["dq"] - run.arrays["dq_other"], axis=1)
print(f"steps where a solver reported a failure: {int((~both_ok).sum())} "
      f"(left out of the difference statistics below, drawn as black crosses)")

fig, ax = plt.subplots(figsize=(11, 3.6))
ax.semilogy(t, np.maximum(logged, 1e-16), color="#BBBBBB", lw=1,
            label="logged: scaled dq vs dq_other")
quiet, busy = both_ok & ~any_active, both_ok & any_active
ax.semilogy(t[quiet], np.maximum(difference[quiet], 1e-16), ".", ms=2,
            color="#1F618D", label="raw, no inequality row active")
ax.semilogy(t[busy], np.maximum(difference[busy], 1e-16), ".", ms=3,
            color="#C0392B", label="raw, some inequality row active")
ax.semilogy(t[~both_ok], np.maximum(difference[~both_ok], 1e-16), "kx", ms=5,
            label="a solver failed")
ax.set_xlabel("time [s]")
ax.set_ylabel("norm(dq_rec - dq_hqp)")
ax.set_title("per-step difference at the states of the bop run")
ax.grid(True, alpha=0.3)
ax.legend(fontsize="small");
""",
    ),
    (
        "code",
        """
def timing_row(label, results, mask):
    ms = 1e3 * np.array([result.solve_time for result in results])[mask]
    failed = sum(not result.success for result in results)
    return [label, int(mask.sum()), np.median(ms), np.percentile(ms, 95), ms.max(), failed]


everything = np.ones(len(main.results), dtype=bool)
display(markdown_table(
    ["solver", "steps", "median ms", "p95 ms", "max ms", "failed solves"],
    [timing_row("recursive (all steps)", main.results, everything),
     timing_row("hqp (all steps)", shadow.results, everything),
     timing_row("recursive (inequality active)", main.results, any_active),
     timing_row("hqp (inequality active)", shadow.results, any_active)]))


def difference_row(label, mask):
    values = difference[mask]
    if not values.size:
        return [label, 0, float("nan"), float("nan")]
    return [label, int(mask.sum()), np.median(values), values.max()]


display(markdown_table(
    ["steps (both solves ok)", "count", "median norm(dq_rec - dq_hqp)", "max"],
    [difference_row("no inequality row active", quiet),
     difference_row("some inequality row active", busy)]))
""",
    ),
    (
        "md",
        r"""
Where no set-based row is active the levels are equalities for both solvers and theory says
they agree: the difference is at round-off level (the projectors are the same SVD bases),
up to the conditioning effects of section 1. With active rows, the two still agree
whenever one row at a time binds above the equality tasks (the QP's optimum lies on the border
where the recursion puts the activated row); the table shows how far apart they are at the
states of this run. Real differences need several rows binding at once (sections 2-4). The
comparison is made at the *same* states: two separate runs would drift apart.
""",
    ),
]

# -- notebook 02: the BOP mission --------------------------------------------------------------
NB02: list[Cell] = [
    (
        "md",
        r"""
# The BOP inspection and valve-turning mission

The scene of the paper: a blowout-preventer stack with a valve panel, as an OctoMap (0.03 m
leaves). The GIRONA 500 inspects it from eight viewpoints (mode 1: 3 big spheres against the
depth-11 cells of the whole map), then approaches the panel and turns `valve2` by 90 degrees
(mode 2: 11 small spheres against the depth-14 cells near the valve). Everything below runs
offline (no MeshCat server): the 3-D views are static HTML pages in iframes.
""",
    ),
    (
        "code",
        """
%matplotlib inline
import html
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import HTML, Markdown, display

from tpqp import report
from tpqp.mission import load_mission
from tpqp.robot import Robot
from tpqp.scenes import bop_layout, bop_structure, trap_layout, trap_structure
from tpqp import simulate
from tpqp.viz import robot_scene_html, write_replay
"""
        + TABLE_HELPER
        + """

workdir = Path(tempfile.mkdtemp(prefix="tpqp_bop_"))
robot = Robot.girona500()
mission = load_mission("bop", nq=robot.nq)
""",
    ),
    (
        "md",
        r"""
## 1. The scene at depth 11 and at depth 14 around the valve

A cell at depth $d$ has side $0.03 \cdot 2^{16-d}$ m: 0.96 m at depth 11 (mode 1, whole map),
0.12 m at depth 14 (mode 2, within `intervention_radius` of the first intervention waypoint).
""",
    ),
    (
        "code",
        """
octree = bop_structure()
layout = bop_layout()
coarse = octree.cells(11)
center = mission.intervention_center
fine = octree.cells(14, center=center, radius=mission.intervention_radius)
valve = layout.handle_tip("valve2")
display(markdown_table(
    ["cells", "depth", "side [m]", "count"],
    [["full-resolution leaves", 16, octree.resolution, octree.num_occupied_leaves],
     ["mode 1: whole map", 11, coarse.size, len(coarse.centers)],
     [f"mode 2: within {mission.intervention_radius} m of the intervention", 14, fine.size,
      len(fine.centers)]]))

fig = plt.figure(figsize=(12, 5.5))
ax = fig.add_subplot(1, 2, 1, projection="3d")
ax.scatter(*coarse.centers.T, s=40, c=coarse.centers[:, 2], cmap="viridis", depthshade=True)
ax.set_title(f"depth 11: {len(coarse.centers)} cells of {coarse.size:.2f} m")
ax2 = fig.add_subplot(1, 2, 2, projection="3d")
ax2.scatter(*fine.centers.T, s=6, c=fine.centers[:, 2], cmap="viridis")
ax2.scatter(*valve, s=80, c="red", marker="*", label="valve2 handle")
ax2.set_title(f"depth 14 around the valve: {len(fine.centers)} cells of {fine.size:.2f} m")
ax2.legend()
for axis in (ax, ax2):
    axis.set_xlabel("x (north)")
    axis.set_ylabel("y (east)")
    axis.set_zlabel("z (down)")
    axis.invert_zaxis()
fig.tight_layout()
""",
    ),
    (
        "md",
        r"""
## 2. The two sphere sets on the robot

Mode 1 (navigation, inspection): a few big spheres enclosing the vehicle and the stowed arm.
Mode 2 (intervention): many small spheres that follow the arm. Drawn at the start
configuration of the mission; the static MeshCat page below can be rotated with the mouse and
each sphere group hidden in its menu.
""",
    ),
    (
        "code",
        """
state = robot.state(mission.start)
u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
fig = plt.figure(figsize=(12, 5))
rows = []
for index, mode in enumerate((1, 2)):
    spheres = robot.safety_spheres(mode)
    centers = state.sphere_centers(spheres)
    ax = fig.add_subplot(1, 2, index + 1, projection="3d")
    for sphere_center, radius in zip(centers, spheres.radii):
        surface = sphere_center[:, None, None] + radius * unit
        ax.plot_surface(*surface, alpha=0.25, color="C0" if mode == 1 else "C1", linewidth=0)
    tool = state.frame_position("tool")
    ax.scatter(*tool, c="k", s=30, label="tool")
    ax.set_title(f"mode {mode}: {len(spheres)} spheres")
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlim(centers[:, 0].min() - 1, centers[:, 0].max() + 1)
    ax.set_ylim(centers[:, 1].mean() - 1.2, centers[:, 1].mean() + 1.2)
    ax.set_zlim(centers[:, 2].mean() + 1.2, centers[:, 2].mean() - 1.2)
    ax.legend()
    rows.append([mode, len(spheres), ", ".join(spheres.unique_frames),
                 f"{spheres.radii.min():.3f}-{spheres.radii.max():.3f}"])
display(markdown_table(["mode", "spheres", "frames", "radii [m]"], rows))
""",
    ),
    (
        "code",
        """
iframe(robot_scene_html(robot, q=mission.start), height=420)
""",
    ),
    (
        "md",
        r"""
## 3. The mission with both solvers

Same mission, same seed; the recursive solver holds the velocity limits by uniform scaling of
`dq`, the HQP as box rows in its top level (`ControllerSettings.velocity_limits = "auto"`).
""",
    ),
    (
        "code",
        """
runs = {}
for solver in ("recursive", "hqp"):
    run = simulate(mission, solver=solver, seed=0)
    run.write(workdir / solver)
    runs[solver] = report.load_run(workdir / solver)

headers = ["", *runs]
fields = [
    ("all waypoints reached", lambda s: s["all_reached"]),
    ("waypoints reached", lambda s: f"{s['waypoints_reached']} / {s['waypoints_total']}"),
    ("failure", lambda s: s.get("failure") or "-"),
    ("valve turned [deg]", lambda s: s["valve_turned_deg"] if s["valve_turned_deg"] is not None
     else "-"),
    ("collision steps", lambda s: s["collisions"]),
    ("min clearance [m]", lambda s: s["min_clearance_m"]),
    ("sim time [s]", lambda s: s["sim_time_s"]),
    ("wall time [s]", lambda s: s["wall_s"]),
    ("solver time median [ms]", lambda s: s["solver_time_ms"]["median"]),
    ("solver time p95 [ms]", lambda s: s["solver_time_ms"]["p95"]),
    ("solver failures", lambda s: s["solver_failures"]),
]
display(markdown_table(headers, [[name, *(get(r.summary) for r in runs.values())]
                                 for name, get in fields]))
""",
    ),
    (
        "code",
        """
fig, axes = plt.subplots(2, 2, figsize=(15, 7), sharex="col")
for column, (solver, record) in enumerate(runs.items()):
    report.plot_clearance(record, ax=axes[0, column])
    report.plot_activation(record, ax=axes[1, column])
    axes[0, column].set_title(f"{solver}: clearance")
    axes[1, column].set_title(f"{solver}: set-based rows")
fig.tight_layout()
""",
    ),
    (
        "md",
        r"""
## 4. Random noise: escaping a concave trap

Scene `trap`: a U-shaped cul-de-sac open towards the start, the goal behind its back wall.
Obstacle avoidance alone stops at the back wall (a local minimum). The random-noise task
(eqs. 13-15) is enabled when the robot has moved less than `noise_trap_distance` in
`noise_window` seconds while obstacle rows are active; it pushes the tool in a random
direction (seeded) until it is `noise_escape_distance` away from the trap. One run with noise,
one without (it times out).
""",
    ),
    (
        "code",
        """
trap_runs = {}
for label, noise in (("random noise on (seed 0)", True), ("random noise off", False)):
    started = time.perf_counter()
    trap_runs[label] = simulate("trap", solver="recursive", seed=0, random_noise=noise)
    print(f"{label}: {time.perf_counter() - started:.1f} s wall")
display(markdown_table(
    ["", *trap_runs],
    [[name, *(get(run.summary) for run in trap_runs.values())] for name, get in (
        ("goal reached", lambda s: s["all_reached"]),
        ("sim time [s]", lambda s: s["sim_time_s"]),
        ("random-noise steps", lambda s: s["random_noise_steps"]),
        ("collision steps", lambda s: s["collisions"]),
        ("min clearance [m]", lambda s: s["min_clearance_m"]),
        ("failure", lambda s: s.get("failure") or "-"),
    )]))

trap_cells = trap_structure().cells(11)
trap = trap_layout()
fig, ax = plt.subplots(figsize=(9, 5.5))
half = trap_cells.size / 2
# light: footprint of every cell (the roof covers the cup); dark: the cells at the depth z of
# the tool's path (the walls of the U it runs into)
path_z = float(np.median(trap_runs["random noise off"].arrays["tool_position"][:, 2]))
at_path_depth = np.abs(trap_cells.centers[:, 2] - path_z) <= half
for centers, color in ((trap_cells.centers, "#EAECEE"), (trap_cells.centers[at_path_depth],
                                                         "#99A3A4")):
    for x, y in np.unique(centers[:, :2], axis=0):
        ax.add_patch(plt.Rectangle((x - half, y - half), 2 * half, 2 * half, color=color))
for (label, run), color in zip(trap_runs.items(), ("#1E8449", "#C0392B")):
    tool = run.arrays["tool_position"]
    ax.plot(tool[:, 0], tool[:, 1], color=color, lw=1.5, label=label)
    noisy = run.arrays["random_noise"].astype(bool)
    if noisy.any():
        ax.plot(tool[noisy, 0], tool[noisy, 1], ".", color="#E67E22", ms=2,
                label="random-noise task enabled")
ax.plot(*trap.start[:2], "ko", label="start")
ax.plot(*trap.goal[:2], "k*", ms=14, label="goal")
ax.set_xlabel("x (north) [m]")
ax.set_ylabel("y (east) [m]")
ax.set_title(f"tool path over the depth-11 cells of the trap (dark: cells at z = {path_z:.2f} m)")
ax.set_aspect("equal")
ax.autoscale()
ax.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.01, 0.5));
""",
    ),
    (
        "md",
        r"""
## 5. The replay

`write_replay` turns a run folder into one self-contained MeshCat page (robot, spheres
switching between idle and active, cells of both modes, waypoints, tool path); it plays in
the iframe below and can be opened from the file path as well.
""",
    ),
    (
        "code",
        """
replay = write_replay(workdir / "hqp", max_fps=5.0)
print(f"{replay} ({replay.stat().st_size / 1e6:.1f} MB)")
iframe(replay.read_text(encoding="utf-8"), height=520)
""",
    ),
]

# -- notebook 03: a campaign ---------------------------------------------------------------------
NB03: list[Cell] = [
    (
        "md",
        r"""
# How often does it work? A small campaign

One tuned run says little about a controller; a success rate over many varied missions, with
its confidence interval, does. This notebook generates random BOP missions
(`tpqp missions random`), runs each with both solvers on a local process pool
(`tpqp campaign`), and compares them from `results.csv`. It is kept small (a few short
missions) so that it runs in a minute; docs/results.md has the figures of a larger one, made
with the same two commands (docs/campaigns.md).
""",
    ),
    (
        "code",
        """
%matplotlib inline
import html
import json
import tempfile
from pathlib import Path

import numpy as np
from IPython.display import HTML, Markdown, display

from tpqp.campaign import plot_campaign, read_results, run_campaign
from tpqp.mission import load_mission
from tpqp.mission_gen import RandomMissionSpec, generate_missions
"""
        + TABLE_HELPER
        + """

workdir = Path(tempfile.mkdtemp(prefix="tpqp_campaign_"))
""",
    ),
    (
        "md",
        r"""
## 1. Random missions

Each mission: a start on an outer ring, facing the structure, then viewpoints on an inner ring
around it (tool poses facing the stack's axis). Here one viewpoint per mission, close to the
start's depth, so that each run is short. A viewpoint that the validator rejects (within
0.1 m of an occupied cell) is drawn again; the same seed gives the same files.
""",
    ),
    (
        "code",
        """
spec = RandomMissionSpec(
    viewpoints=(1, 1), radius=(5.0, 5.5), depth=(0.5, 1.5),
    start_radius=(6.5, 7.0), start_depth=(0.0, 0.5), step_deg=(30.0, 60.0),
)
generated = generate_missions("bop", 3, seed=0, out_dir=workdir / "missions", spec=spec)
print(f"{len(generated.paths)} missions, {generated.viewpoint_redraws} viewpoint redraws")
for path in generated.paths:
    mission = load_mission(path)
    view = mission.waypoints[0]
    print(f"{mission.name}: start {mission.start[:3].round(2)}, viewpoint {view.position}")
""",
    ),
    (
        "md",
        r"""
## 2. The campaign

Every mission x solver x seed x route runs through `tpqp.simulate`, the function
behind `tpqp run`, on a pool of worker processes that build the robot and the scene once each.
`results.csv` is rewritten atomically after each run, so rerunning the same call resumes.
""",
    ),
    (
        "code",
        """
out = workdir / "campaign"
result = run_campaign(generated.paths, out, solvers=["recursive", "hqp"], seeds=[0],
                      workers=2, progress=False)
print({key: result.summary[key] for key in ("runs_total", "runs_executed", "runs_reused")})
again = run_campaign(generated.paths, out, solvers=["recursive", "hqp"], seeds=[0],
                     workers=2, progress=False)
print("second call:", {key: again.summary[key] for key in ("runs_executed", "runs_reused")})

rows = read_results(out / "results.csv")
display(markdown_table(
    ["mission", "solver", "completed", "waypoints", "min clearance [m]", "sim time [s]",
     "random-noise steps", "failure"],
    [[r["mission"], r["solver"], r["completed"], f"{r['waypoints_reached']}/{r['waypoints_total']}",
      r["min_clearance_m"], r["sim_time_s"], r["random_noise_steps"], r["failure"] or ""]
     for r in rows]))
""",
    ),
    (
        "md",
        r"""
## 3. Solvers compared

`summary.json` holds, per solver x route, the success rate with its 95 % Wilson interval,
the runs with a collision and the median and worst minimum clearance. With a handful of
missions the intervals are wide: telling the solvers apart takes hundreds of missions.
""",
    ),
    (
        "code",
        """
summary = json.loads((out / "summary.json").read_text())
display(markdown_table(
    ["solver", "route", "completed", "rate", "95 % interval", "runs with collisions",
     "median min clearance [m]", "worst [m]"],
    [[g["solver"], g["route"], f"{g['completed']}/{g['runs']}", g["rate"],
      f"[{g['ci95'][0]:.2f}, {g['ci95'][1]:.2f}]", g["collisions"],
      g["min_clearance_m"]["median"], g["min_clearance_m"]["worst"]]
     for g in summary["groups"]]))
display(plot_campaign(rows))
""",
    ),
]


NOTEBOOKS: dict[str, list[Cell]] = {
    "01_recursive_vs_hqp.ipynb": NB01,
    "02_bop_mission.ipynb": NB02,
    "03_campaign.ipynb": NB03,
}


def build(cells: list[Cell]) -> nbformat.NotebookNode:
    """A notebook (without outputs) from ``(kind, source)`` cells, kernel python3."""
    notebook = new_notebook()
    notebook.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3 (ipykernel)",
        "language": "python",
    }
    notebook.metadata["language_info"] = {"name": "python"}
    for kind, source in cells:
        text = source.strip("\n")
        if kind == "md":
            notebook.cells.append(new_markdown_cell(text))
        elif kind == "code":
            notebook.cells.append(new_code_cell(text))
        else:
            raise ValueError(f"unknown cell kind {kind!r} (expected 'md' or 'code')")
    for index, cell in enumerate(notebook.cells):
        cell["id"] = f"cell-{index:02d}"  # stable ids: regenerating gives the same file
    return notebook


def render(cells: list[Cell]) -> str:
    """The notebook file content for ``cells``."""
    notebook = build(cells)
    nbformat.validate(notebook)
    return nbformat.writes(notebook) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` compare) every notebook; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if a notebook is stale")
    parser.add_argument("--out", type=Path, default=NOTEBOOK_DIR, help="output folder")
    args = parser.parse_args(argv)
    stale = []
    for name, cells in NOTEBOOKS.items():
        path = args.out / name
        content = render(cells)
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != content:
                stale.append(name)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(content, encoding="utf-8")
        print(f"wrote {path}")
    if stale:
        print(f"out of date (run scripts/make_notebooks.py): {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
