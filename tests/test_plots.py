import numpy as np

from trex_core import plots


def test_training_curve_marks_the_exported_chunk_and_the_paper():
    card = {
        "training": {
            "behaviour_exported_step": 20,
            "behaviour_probes": [
                {"step": 10, "probe_score": 1.0},
                {"step": 20, "probe_score": 3.0},
                {"step": 30, "probe_score": 2.0},
            ],
        }
    }
    fig = plots.training(card, paper_score=2.5)
    ax = fig.axes[0]
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [10, 20, 30])
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), [1.0, 3.0, 2.0])
    np.testing.assert_array_equal(ax.collections[0].get_offsets(), [[20, 3.0]])  # the exported chunk
    assert ax.lines[1].get_ydata()[0] == 2.5
    # an exported step that no probe saw (a population probed once, at the end) is not marked
    card["training"]["behaviour_exported_step"] = 25
    assert not plots.training(card).axes[0].collections
