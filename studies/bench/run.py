"""`harness bench` as the docs' tables: the solvers on the bank of OCP instances, the closed
loop's real-time factors against the limit of its compiled cores, and the camera's frame
times. Runs `harness bench --json` once (a few minutes; quiet the machine first: these are
timings) and writes results.md beside this file.

    python studies/bench/run.py
"""

import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from provenance import publish  # noqa: E402

SOLVERS = {
    "bfgs": "`bfgs` (ours, default)",
    "paper-gd": "`paper-gd` (the paper's)",
    "ipopt": "`ipopt` (CasADi)",
}


def solver_table(result: dict) -> list[str]:
    bank = result["bank"]
    lines = [
        f"The solvers on {bank['instances']} OCP instances ({bank['with_obstacle']} with the obstacle term "
        f"active, {bank['with_visibility']} visibility, {bank['with_saturation']} saturation); "
        f"costs against `{result['reference']}`; {result['timing']}.",
        "",
        "| solver | median [ms] | p99 [ms] | max [ms] | cost / reference, p99 | within 0.1 % "
        "| iterations (median) | success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in result["solvers"].items():
        lines.append(
            f"| {SOLVERS.get(name, name)} | {s['median_ms']:.3g} | {s['p99_ms']:.3g} | {s['max_ms']:.3g} "
            f"| {s['cost_ratio_p99']:.7g} | {100 * s['within_0.1pct_of_reference']:.0f} % "
            f"| {s['median_iterations']:g} | {100 * s['success_rate']:.1f} % |"
        )
    return lines


def loop_table(loop: dict) -> list[str]:
    lines = [
        "",
        "The closed loop on the paper scenario (118.6 s of flight), real time factors:",
        "",
        "| loop | real-time factor | on the objects' path | limit of its compiled cores | share of the limit |",
        "|---|---|---|---|---|",
    ]
    for plant in ("pointmass", "jsbsim"):
        lines.append(
            f"| {plant} | {loop[f'{plant}_rtf']:.0f}x | {loop[f'{plant}_objects_rtf']:.0f}x "
            f"| {loop[f'{plant}_limit_rtf']:.0f}x | {loop[f'{plant}_share_of_limit']:.2f} |"
        )
    lines.append(f"| jsbsim, rendered camera | {loop['jsbsim_rendered_rtf']:.0f}x | | | |")
    lines += [
        "",
        "The objects' path is the same run without the compiled tick (`run(compiled_tick=False)`),",
        "measured in the same process.",
    ]
    return lines


def perception_table(p: dict) -> list[str]:
    return [
        "",
        "One camera frame (render, detect, associate), over a run's frames:",
        "",
        "| frame | median [ms] | p99 [ms] |",
        "|---|---|---|",
        f"| plain scene, class detector | {p['rendered_frame_ms_median']:.2f} | {p['rendered_frame_ms_p99']:.2f} |",
        f"| fields and clouds, contrast detector | {p['scene_frame_ms_median']:.2f} | {p['scene_frame_ms_p99']:.2f} |",
        f"| perception error model | {p['error_model_frame_ms_median']:.2f} | {p['error_model_frame_ms_p99']:.2f} |",
    ]


def main() -> int:
    started = time.perf_counter()
    done = subprocess.run(["harness", "bench", "--json"], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.stderr.write(done.stderr)
        return done.returncode
    result = json.loads(done.stdout)
    body = "\n".join(
        [*solver_table(result), *loop_table(result["closed_loop"]), *perception_table(result["perception"])]
    )
    return publish(HERE / "results.md", "python studies/bench/run.py", started, body)


if __name__ == "__main__":
    sys.exit(main())
