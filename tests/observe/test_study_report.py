from legiq_torch.observe.analysis import study_results
from legiq_torch.observe.design import StudyDesign
from legiq_torch.observe.figures import make_study_figures
from legiq_torch.observe.observer_model import ObserverModel
from legiq_torch.observe.power import SimulatedStudies, power_analysis
from legiq_torch.observe.study_report import interval, render_study_report, write_study_report
from support_observe import tiny_study

import numpy as np


def _documents():
    study, design = tiny_study(), StudyDesign(per_group=2, pauses=2)
    rows = SimulatedStudies(study, design, ObserverModel()).rows(6, np.random.default_rng(0))
    simulation = {"participants": 6, "seed": 0, **ObserverModel().to_dict()}
    results = study_results(study, design.to_dict(), rows, [simulation], draws=200)
    return results, power_analysis(study, design, ObserverModel(), sizes=(4, 8), replicates=2, draws=100)


def test_study_md_prints_the_results_document_s_numbers():
    results, power = _documents()
    text = render_study_report(results, power)
    assert text.startswith("# Observer study\n\n**Simulated answers**: 6 Boltzmann-rational observers")
    for row in results["goal"]:
        assert f"| {row['algorithm']} | {row['phase']} | {row['n']} | {interval(row)} |" in text
    for effect in results["effects"]:
        assert f"| {effect['effect']} | {interval(effect)} |" in text
    assert "Goals known: not recorded by this study's stimuli" in text
    assert f"Expected calibration error: {results['calibration']['expected_calibration_error']:.3f}." in text
    assert "## Power analysis" in text and "| n=4 | n=8 |" in text
    assert "## Power analysis" not in render_study_report(results, None)


def test_the_figures_and_the_report_are_written(tmp_path):
    results, power = _documents()
    paths = make_study_figures(results, power, tmp_path / "figures")
    assert [p.name for p in paths] == ["goal_accuracy.png", "explore_exploit.png", "calibration.png", "power.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    assert write_study_report(results, power, tmp_path).read_text() == render_study_report(results, power)
