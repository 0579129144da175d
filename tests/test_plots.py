"""The teaching pictures: the architecture's shapes are those the step really makes, and the graph
picture is drawn for a file of one layout and of one graph per episode."""
import re

import numpy as np

import episodes as ep
import plots
import sims
import swarmnet as sn


def shapes(text):
    return [tuple(int(n) for n in re.findall(r"\d+", found)) for found in re.findall(r"\(B, ([\d, ]+)\)", text)]


def test_the_architectures_shapes_are_the_steps_own():
    config = sn.Config(conv=(5, 6, 7), edge=(8, 9), node=(10, 11), aggregation="mean")
    boxes = plots.architecture_boxes(config, agents=4, context=2)
    params = sn.init_params(config, np.random.default_rng(0), np.float64)
    kind = np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * 4)
    graph = sn.Graph.build(kind, ep.edge_types(kind), dtype=np.float64)
    scales = sn.Scales(np.zeros(4), np.ones(4), np.ones(4), 1.0, 0.1)
    window = np.zeros((3, config.window, 6, 4))
    prediction, _ = sn.step_forward(window, params, config, graph, scales)
    drawn = [shapes(tensor) for _, tensor in boxes]
    assert drawn[0] == [window.shape[1:]] and drawn[-1] == [prediction.shape[1:]]
    assert drawn[1] == [(6, params["conv2.W"].shape[2])]
    assert f"({params['edge3.0.W'].shape[0]})" in boxes[2][0] and f"= {len(graph.src[3])} agent" in boxes[2][1]
    assert f"({params['node.0.W'].shape[0]})" in boxes[4][0] and drawn[4] == [(4, params["node.1.W"].shape[1])]
    assert "dt x the new velocity" not in plots.architecture_boxes(
        sn.Config(readout="change"), 4, 2)[-1][0]


def test_the_graph_is_drawn_for_one_layout_and_for_a_graph_per_episode(tmp_path):
    data = sims.simulate("chaser", 2, agents=4, seed=0, steps=10)
    plots.plot_graph(data, 1, 3, str(tmp_path / "one.png"))
    data["edge_type"] = np.broadcast_to(data["edge_type"], (2,) + data["edge_type"].shape).copy()
    data["edge_type"][1] = 0
    plots.plot_graph(data, 1, 3, str(tmp_path / "per.png"))
    for name in ("one.png", "per.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
