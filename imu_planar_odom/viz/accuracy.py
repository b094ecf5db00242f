"""
The accuracy table of ``make demo`` (``out/demo/accuracy.md``), as Markdown.

Each experiment is scored per algorithm and bias mode against its ground truth
(:mod:`imu_planar_odom.core.scoring`); the paper's numbers stand beside ours where it gives
one. Distances in m (or cm where said), headings in degrees, biases in the units named.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.core.scoring import CircleFit, Score

#: Algorithm number -> short name.
ALGORITHM_NAMES = {1: '1: accel + gyro', 2: '2: accel only', 3: '3: strapdown'}

#: Bias mode -> how ``track`` runs it.
MODE_FLAGS = {'rest': '`--bias rest --no-zupt` (the paper)',
              'zupt': '`--zupt` (the live node)',
              'zero-drift': '`--bias zero-drift` (offline)'}


@dataclass(frozen=True)
class ExperimentScores:
    """
    One experiment's results.

    :param title: the experiment.
    :param scores: (algorithm, mode) -> its score; mode ``rest``, ``zupt`` or ``zero-drift``.
    :param bias: the rest-window biases the tracker measured.
    :param true_bias: the true a_fwd, a_left (m/s², base_link) and w_z (rad/s) at rest.
    :param zero_drift_a_fwd: the forward offset the zero-drift fit found (its first moving
        segment), m/s², or ``None``.
    :param circles: the wheel's per-turn circle fit of Algorithm 1 (rest), if it is the wheel.
    """

    title: str
    scores: dict[tuple[int, str], Score]
    bias: RestBias
    true_bias: tuple[float, float, float]
    zero_drift_a_fwd: float | None = None
    circles: CircleFit | None = None


def _rows(results: Sequence[ExperimentScores]) -> list[str]:
    """Return the rows of the main table."""
    rows = []
    for r in results:
        for (alg, mode), s in r.scores.items():
            rows.append(f'| {r.title} | {ALGORITHM_NAMES[alg]} | {mode} | {s.rmse_m:.3f} | '
                        f'{s.end_error_m:.3f} | {s.path_length_error_m:+.3f} '
                        f'({s.path_length_error_pct:+.1f} %) | {s.heading_error_deg:+.2f} |')
    return rows


def render_markdown(results: Sequence[ExperimentScores], paper_zero_drift_g: float,
                    g0: float, preamble: str, heading_drift_deg: tuple[float, float]) -> str:
    """
    Return ``accuracy.md``.

    :param results: the experiments; the wheel is the one with :attr:`circles`.
    :param paper_zero_drift_g: the paper's zero-drift forward offset, g.
    :param g0: standard gravity, m/s².
    :param preamble: how the numbers were made, one paragraph.
    :param heading_drift_deg: measured heading drift over 15 s at rest (compensated,
        uncompensated), deg.
    """
    lines = ['# Accuracy against ground truth', '', preamble, '',
             'Bias modes: ' + '; '.join(f'**{m}** = {f}' for m, f in MODE_FLAGS.items()) + '.',
             '', '| experiment | algorithm | biases | position RMSE [m] | end-point error [m] | '
             'path length error [m] | final heading error [deg] |',
             '|---|---|---|---:|---:|---:|---:|']
    lines += _rows(results)
    lines += ['', "## The paper's numbers beside ours", '',
              '| quantity | paper (iPhone 4) | ours (simulated iPhone 4) |', '|---|---|---|']
    wheel = next((r for r in results if r.circles is not None), None)
    if wheel is not None:
        c = wheel.circles
        lines.append(f'| wheel: radius of the circles traced by Algorithm 1 | about 22 cm | '
                     f'{c.overall[2] * 100:.1f} cm over all turns; per turn '
                     f'{c.radii.min() * 100:.1f}-{c.radii.max() * 100:.1f} cm '
                     f'({c.turns} turns) |')
        lines.append(f'| wheel: drift of the circle centre over the turns | "little offset in '
                     f'the central point" | {c.centre_drift_m * 100:.1f} cm |')
    first = results[0]
    b, true_w = first.bias, first.true_bias[2]
    lines.append(f'| gyro bias, mean over the rest window ({b.samples} samples) | '
                 f'5·10⁻³ rad/s | {b.w_z * 1e3:.2f}·10⁻³ ± {b.w_z_se * 1e3:.2f}·10⁻³ rad/s '
                 f'(true {true_w * 1e3:.1f}·10⁻³) |')
    comp, raw = heading_drift_deg
    lines.append(f'| heading drift over 15 s at rest | under 5° predicted | {raw:+.2f}° '
                 f'uncompensated, {comp:+.2f}° with the rest-window bias removed |')
    for r in results:
        if r.zero_drift_a_fwd is None:
            continue
        fit_g, rest_g = r.zero_drift_a_fwd / g0, r.bias.a_fwd / g0
        lines.append(f'| {r.title}: forward offset that stops the velocity drift (zero-drift '
                     f'fit) against the rest mean | {paper_zero_drift_g * 1e3:.1f}·10⁻³ g, '
                     f'more than 30 % from the rest mean | {fit_g * 1e3:.2f}·10⁻³ g fitted, '
                     f'rest mean {rest_g * 1e3:.2f}·10⁻³ g: '
                     f'{100 * abs(fit_g - rest_g) / abs(fit_g):.0f} % apart |')
    ratios = [f'{r.title}: {r.scores[(2, "rest")].rmse_m / r.scores[(1, "rest")].rmse_m:.0f}×'
              for r in results if (1, 'rest') in r.scores and (2, 'rest') in r.scores
              and r.scores[(1, 'rest')].rmse_m > 0]
    lines.append('| Algorithm 2 against Algorithm 1 (rest) | "much better" tracing with '
                 'Algorithm 1 | RMSE of Algorithm 2 over Algorithm 1: ' + '; '.join(ratios)
                 + ' |')
    lines += ['', '## Biases: rest-window mean against the truth', '',
              '| experiment | a_fwd [m/s²] | true | a_left [m/s²] | true | w_z [rad/s] | true |',
              '|---|---:|---:|---:|---:|---:|---:|']
    for r in results:
        b, t = r.bias, r.true_bias
        lines.append(f'| {r.title} | {b.a_fwd:+.4f} ± {b.a_fwd_se:.4f} | {t[0]:+.4f} | '
                     f'{b.a_left:+.4f} ± {b.a_left_se:.4f} | {t[1]:+.4f} | '
                     f'{b.w_z:+.5f} ± {b.w_z_se:.5f} | {t[2]:+.5f} |')
    return '\n'.join(lines) + '\n'
