"""One declaration per environment (trex_core.environments): every module reads its views, and every declaration
is whole and consistent with the environment it declares."""

from dataclasses import fields

from trex_core import environments, envs, motion, paper, proxies
from trex_core.experts import recipe
from trex_core.training import TrainConfig


def test_every_declaration_matches_its_environment():
    for name, d in environments.DECLARED.items():
        spec = envs.spec(name)
        assert spec.env_id == d.env_id and len(d.objectives) == len(d.rewards) == spec.n_obj, name
        assert set(d.proxy) <= {f.name for f in fields(TrainConfig)}, name
        assert all(0 <= c < spec.obs_dim for c in d.columns.values()), name
        assert d.gait is None or all(0 <= c < spec.obs_dim for c in d.gait), name
        if d.recipe is not None:
            recipe.default_config(name).check()  # the recipe is a valid expert recipe


def test_the_papers_three_are_marked_and_every_view_reads_the_declarations():
    assert paper.ENVS == ("halfcheetah", "ant", "swimmer") == tuple(environments.paper_envs())
    assert all(d.hypervolume and d.body for d in environments.paper_envs().values())
    assert envs.OBJECTIVES == {n: d.objectives for n, d in environments.DECLARED.items()}
    assert envs.objective_names("mo-hopper-v5") == ("forward speed", "jump height", "energy")
    assert proxies.PROXY == {n: d.proxy for n, d in environments.DECLARED.items() if d.proxy}
    assert recipe.RECIPES.keys() == {n for n, d in environments.DECLARED.items() if d.recipe is not None}
    assert motion.COLUMNS.keys() == {"halfcheetah", "mo-hopper-v5"} and motion.GAIT["halfcheetah"] == (0, 8)
    assert paper.NAMES == {n: d.display for n, d in environments.paper_envs().items()}
