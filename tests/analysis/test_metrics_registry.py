"""The metric registry (cosim.analysis.metrics) names the robot's locomotion metrics by module path:
the framework, a sweep included, loads without cosim.robot, and the first use of one loads it."""

import subprocess
import sys

from cosim.analysis import metrics


def _run(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_the_framework_never_imports_the_robot():
    out = _run("import sys, cosim.analysis.metrics as m, cosim.sweep, cosim.fmi.exporter, cosim.fmi.importer.component\n"
               "print(sorted(m.METRICS) == sorted(set(m.METRICS)), 'speed' in m.METRICS, "
               "any(k.startswith('cosim.robot') for k in sys.modules))")
    assert out == "True True False"


def test_a_robot_metric_loads_its_module_and_argument_kinds_on_first_use():
    out = _run("import sys, cosim.analysis.metrics as m\n"
               "speed = m.METRICS['speed']\n"
               "print(speed.name, speed.unit, speed.arg, 'cosim.robot.metrics' in sys.modules, "
               "sorted(k for k in m.ARGUMENTS))")
    assert out == "speed m/s body True ['body', 'heading', 'valve']"


def test_robot_metrics_keep_their_names_units_and_documentation():
    from cosim.robot import metrics as robot_metrics
    assert metrics.METRICS["speed"] is robot_metrics.SPEED
    assert metrics.METRICS["final_heading"] is robot_metrics.FINAL_HEADING
    assert (robot_metrics.FINAL_HEADING.unit, robot_metrics.FINAL_HEADING.arg) == ("rad", "heading")
    assert robot_metrics.SPEED.doc == "mean speed of the body's centre over whole valve cycles"
