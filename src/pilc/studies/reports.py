"""The text that ``pilc reproduce chemical|robot`` prints: tables of at most 100 columns.

Every table goes through :func:`pilc.viz.tables.text_table` (aligned columns,
wrapped into blocks when wide) and :func:`pilc.viz.tables.format_number` (four
significant digits in every cell). A run whose E grows at its end or whose
loop diverged is flagged in the table itself, by the one rule of
:func:`pilc.viz.tables.trend` (against the noise floor and the run's own
scatter), said in the table's legend as :func:`pilc.viz.tables.flag_legend`
says it.
"""

from pilc.viz.tables import (column_headers, columns_to_rows, flag_legend, format_column, format_number,
                             noise_floor, text_table, trend, wrap)

__all__ = ["chemical_report", "robot_report", "robot_tables_report", "mismatch_grid_report", "robot_noise_floor",
           "robot_flag", "missed_pole_radius"]


def robot_noise_floor(noise_std, n_samples):
    """``(floor, scatter)`` of the robot's measured E: both joints carry noise of ``noise_std`` rad.

    Parameters
    ----------
    noise_std : float
    n_samples : int
        Samples of a trial.
    """
    return noise_floor([noise_std, noise_std], n_samples)


def robot_flag(E, study, diverged=False):
    """The flag of a run of the robot study (:func:`pilc.viz.tables.trend` at the study's noise floor).

    Parameters
    ----------
    E : array_like or None
    study : pilc.studies.robot.RobotStudy
    diverged : bool
    """
    floor, scatter = robot_noise_floor(study.noise_std, study.reference.shape[0])
    return trend(E, diverged or E is None, floor, scatter)


def _lines(lines):
    return "\n".join(wrap(line) for line in lines)


def chemical_report(results, reading, seed, integrators):
    """The table of ``pilc reproduce chemical``, with the paper's numbers beside pilc's.

    Parameters
    ----------
    results : dict
        ``label -> TrialResult`` of :func:`pilc.studies.chemical.run`.
    reading : pilc.studies.chemical.DisturbanceReading
    seed : int
    integrators : dict
        ``label -> number of integrators in D(z)``.

    Returns
    -------
    str
    """
    from pilc.studies.chemical.reconstruction import PAPER_E, PAPER_RATIO

    published = {("double_integrator", 0): PAPER_E["double_integrator"],
                 ("double_integrator", 6): PAPER_E["double_integrator_seed6"],
                 ("single_integrator", 0): PAPER_E["single_integrator"]}
    labels = list(results)
    header, columns = ["trial"], []
    for label in labels:
        name = "D2" if integrators[label] == 2 else f"D{integrators[label]}"
        header.append(f"{name} pilc")
        columns.append(results[label].E)
        if (label, seed) in published:
            paper = published[(label, seed)]
            header.append(f"{name} paper")
            columns.append([paper[min(k, 2)] for k in range(len(results[label].E))])
    rows = [[str(k + 1)] + row for k, row in enumerate(columns_to_rows([format_column(c) for c in columns]))]
    flags = [trend(results[label].E, results[label].diverged is not None) for label in labels]  # no measurement noise
    lines = [f"Chemical-process study (Sec. 5), disturbance seed {seed}, reading {reading.name!r}",
             f"reading: {reading.summary()}"]
    if reading.is_fitted:
        lines.append("RECONSTRUCTION: the numbers named 'fitted' were chosen to match the paper's seed-0 E "
                     "values; --disturbance output is the same reading unfitted")
    lines += ["E_k = sum_p (r(p) - y_k(p))^2; D2: D = (1 - z^-1)^2, D1: D = 1 - z^-1; paper: Sec. 5 "
              "(E_k for k >= 3 is its settled value)", ""]
    lines += text_table(header, rows)
    if any(flags):
        lines.append("flags: " + ", ".join(f"{label} {flag}" for label, flag in zip(labels, flags) if flag))
        lines.append(flag_legend(flags))
    if {"double_integrator", "single_integrator"} <= set(labels):
        double, single = results["double_integrator"].E, results["single_integrator"].E
        lines.append("")
        lines.append(f"last-trial ratio D1 / D2: {format_number(single[-1] / double[-1], 3)} "
                     f"(paper: {PAPER_RATIO:g})")
        if len(double) > 1:
            text = f"E_2 / E_1: D2 {format_number(double[1] / double[0], 3)}"
            if seed in (0, 6):
                paper = PAPER_E["double_integrator_seed6" if seed == 6 else "double_integrator"]
                text += f" (paper: {format_number(paper[1] / paper[0], 3)})"
            text += f", D1 {format_number(single[1] / single[0], 3)}"
            if seed == 0:
                paper = PAPER_E["single_integrator"]
                text += f" (paper: {format_number(paper[1] / paper[0], 3)})"
            lines.append(text)
    return _lines(lines)


def missed_pole_radius(law_description):
    """``(achieved, asked)`` when a law's design missed its ``pole_radius`` (the PoleRadiusWarning case), else ``None``.

    Parameters
    ----------
    law_description : dict or None
        A law's ``describe()`` (a run's ``metadata["law"]``); a law with a
        trial-1 feedback design describes it under ``"feedback"``.
    """
    if not law_description:
        return None
    feedback = law_description.get("feedback", law_description)
    asked, achieved = feedback.get("pole_radius"), feedback.get("achieved_pole_radius")
    if asked is None or achieved is None or not achieved > asked:
        return None
    return float(achieved), float(asked)


def _missed_radius(runs):
    """The PoleRadiusWarning of the designs, said once in the report (the study designs them with it silenced)."""
    missed = []
    for run in runs:
        pair = missed_pole_radius(None if run.result is None else run.result.metadata.get("law"))
        if pair is not None:
            missed.append(f"{run.label} {pair[0]:.4f} > {pair[1]:g}")
    if not missed:
        return []
    return [f"PoleRadiusWarning: closed-loop pole radius above the pole_radius asked for: {', '.join(missed)}; "
            "N and Np do not reach the Riccati gain of eq. (36) (Table 1's design, kept as the paper gives it; "
            "`pilc run examples/robot.toml` warns the same)"]


def robot_report(runs, sweep, study, mismatch, seed):
    """The tables of ``pilc reproduce robot``: E_k per run, then the phase-lead sweep.

    Parameters
    ----------
    runs : list of pilc.studies.robot.RobotRun
    sweep : list of dict
        :func:`pilc.studies.robot.phase_lead_sweep`.
    study : pilc.studies.robot.RobotStudy
    mismatch : dict
        ``gain_error``, ``delay``, ``noise_std``, ``quantisation``.
    seed : int

    Returns
    -------
    str
    """
    gain = ", ".join(f"{g:+g}" for g in mismatch["gain_error"])
    lines = [f"Robot study (Sec. 6), simulated, seed {seed}: joint gain errors {gain}, "
             f"delay {mismatch['delay']} samples,",
             f"noise std {mismatch['noise_std']:g} rad, quantisation {mismatch['quantisation']:g} rad",
             f"E_k = sum_p ||r(p) - y_k(p)||^2 (rad^2) on the measured output; noise floor "
             f"{format_number(study.noise_floor)}; radius: achieved closed-loop pole radius", ""]
    n_trials = max((len(run.E) for run in runs if run.E is not None), default=0)
    header = ["run", "radius", "flag"] + [f"E_{k + 1}" for k in range(n_trials)]
    columns = [format_column([None if run.E is None else run.E[k] for run in runs]) for k in range(n_trials)]
    rows, stopped = [], []
    for run, cells in zip(runs, columns_to_rows(columns) if n_trials else [[] for _ in runs]):
        radius = "-" if run.pole_radius is None else f"{run.pole_radius:.3f}"
        rows.append([run.label, radius, robot_flag(run.E, study)] + cells)
        if run.E is None:
            stopped.append(f"{run.label}: {run.diverged}")
    lines += text_table(header, rows)
    flags = [row[2] for row in rows]
    lines += [flag_legend(flags)] if any(flags) else []
    lines += stopped
    lines += _missed_radius(runs)
    lines += ["", "phase-lead sweep (40), lead 3, u_1 = r; rho: spectral radius of the lifted trial operator"]
    n_sweep = max((len(row["E"]) for row in sweep if row["E"] is not None), default=0)
    header = ["gain", "rho", "flag"] + [f"E_{k + 1}" for k in range(n_sweep)]
    columns = [format_column([None if row["E"] is None else row["E"][k] for row in sweep]) for k in range(n_sweep)]
    rows = []
    for row, cells in zip(sweep, columns_to_rows(columns) if n_sweep else [[] for _ in sweep]):
        rho = "-" if row["spectral_radius"] is None else f"{row['spectral_radius']:.4f}"
        rows.append([f"{row['gain']:g}", rho, robot_flag(row["E"], study)] + cells)
    lines += text_table(header, rows)
    flags = [row[2] for row in rows]
    lines += [flag_legend(flags)] if any(flags) else []
    finished = [row for row in sweep if row["E"] is not None]
    if finished:
        best = min(finished, key=lambda row: min(row["E"]))
        lines.append(f"lowest E {format_number(min(best['E']))} at gain {best['gain']:g} "
                     "(paper, on the robot: 1.72)")
    return _lines(lines)


def robot_tables_report(harmonics_rows, pole_radius_table):
    """The ``--tables`` part of ``pilc reproduce robot``.

    Parameters
    ----------
    harmonics_rows : list of dict
        :func:`pilc.studies.robot.harmonics_table`.
    pole_radius_table : dict
        :func:`pilc.studies.robot.pole_radius_table`.

    Returns
    -------
    str
    """
    lines = ["", "E against the harmonics l embedded in D(z) (Table 1 design):"]
    rows, failures = [], []
    for row in harmonics_rows:
        if "error" in row:
            rows.append([str(row["harmonics"]), f"{row['energy_fraction']:.4f}", "-", "-", "-"])
            failures.append(f"l = {row['harmonics']}: no design: {row['error']}")
        else:
            rows.append([str(row["harmonics"]), f"{row['energy_fraction']:.4f}", f"{row['pole_radius']:.3f}",
                         format_number(row["E_first"]), format_number(row["E_last"])])
    # One notation per column.
    for column in (3, 4):
        key = "E_first" if column == 3 else "E_last"
        cells = format_column([row.get(key) for row in harmonics_rows])
        for row, cell in zip(rows, cells):
            row[column] = cell
    lines += text_table(["l", "energy", "radius", "E_1", "E_last"], rows)
    lines += failures
    lines += ["", "achieved closed-loop pole radius against N and Np (lambda = 0.7):"]
    Nps = sorted({Np for _, Np in pole_radius_table})
    Ns = sorted({N for N, _ in pole_radius_table})
    rows = [[str(N)] + [f"{pole_radius_table[(N, Np)]:.4f}" for Np in Nps] for N in Ns]
    lines += text_table(["N"] + [f"Np = {Np}" for Np in Nps], rows)
    return _lines(lines)


def mismatch_grid_report(rows, n_samples=None):
    """The table of ``pilc reproduce robot --mismatch-grid``: E_1 / E_last per run and plant.

    Parameters
    ----------
    rows : list of dict
        :func:`pilc.studies.robot.mismatch_grid`.
    n_samples : int, optional
        Samples of a trial, for the noise floor of the flags (default: the
        robot's reference, :func:`pilc.studies.robot.arm.paper_pick_and_place`).

    Returns
    -------
    str
    """
    if n_samples is None:
        from pilc.studies.robot.arm import paper_pick_and_place

        n_samples = paper_pick_and_place().joint_angles.shape[0]
    labels = [run["label"] for run in rows[0]["runs"]]
    codes, legend = column_headers(labels, first=len("gain delay noise"))
    table, flags = [], []
    for row in rows:
        cells = []
        for run in row["runs"]:
            E = run["E"]
            if E is None:
                cells.append("DIVERGED")
                flags.append("DIVERGED")
            else:
                flag = trend(E, False, *robot_noise_floor(row.get("noise_std", 0.0), n_samples))
                flags.append(flag)
                cells.append(f"{format_number(E[0], 3)}/{format_number(E[-1], 3)}" + (f" {flag}" if flag else ""))
        table.append([f"{row['gain_error']:g}", str(row["delay"]), "on" if row["noise"] else "off"] + cells)
    # The first three columns are one key: keep them together in every block.
    merged_header = ["gain delay noise"] + codes
    merged = [[f"{r[0]:>4} {r[1]:>5} {r[2]:>5}"] + r[3:] for r in table]
    lines = ["E_1 / E_last per run over the mismatch grid (gain error +g / -g on the joints, delay in samples)",
             ""]
    lines += text_table(merged_header, merged)
    lines.append("")
    lines += [flag_legend(flags)] if any(flags) else []
    lines += legend
    return _lines(lines)
