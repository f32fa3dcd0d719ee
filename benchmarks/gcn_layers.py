"""The GCN policy's layers: dense normalised adjacency (the policy's path) against PyG's GCNConv message
passing over the batch's disjoint union (the reference), measured in the same run.

For each batch size: the median wall seconds of a forward and backward pass (an actor minibatch of the
training: 32 flows x 80 steps / 4 minibatches = 640 graphs) and of a no-grad forward of one graph (the
rollout evaluates the actor flow by flow), on the scenario's probe graph. One JSON line per batch size.

    python benchmarks/gcn_layers.py --batch 640 1
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from afc_graph.scenario import load_scenario
from agents.policies import GCNPolicy, batched_edge_index


def reference(gcn: GCNPolicy, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
    b, n, _ = x.shape
    h = torch.tanh(gcn.encode(gcn.normaliser(x))).reshape(b * n, -1)
    union = batched_edge_index(edge_index, b, n)
    h = torch.tanh(gcn.conv2(torch.tanh(gcn.conv1(h, union)), union))
    return gcn.head(torch.tanh(gcn.decode(h)).reshape(b, n, -1).mean(1))[:, 0]


def timed(fn, repeats: int, backward: bool) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        if backward:
            fn().sum().backward()
        else:
            with torch.no_grad():
                fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch", type=int, nargs="+", default=[640, 1])
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--repeats", type=int, default=15)
    args = p.parse_args(argv)
    torch.manual_seed(0)
    scenario = load_scenario(args.scenario)
    graph = scenario.probe_graph(scenario.layout())
    edge_index, n = graph.edge_index("cpu"), graph.num_nodes
    gcn = GCNPolicy()
    rows = []
    for b in args.batch:
        x = torch.randn(b, n, 3)
        backward = b > 1
        dense = timed(lambda: gcn(x, edge_index), args.repeats, backward)  # noqa: B023
        pyg = timed(lambda: reference(gcn, x, edge_index), args.repeats, backward)  # noqa: B023
        with torch.no_grad():
            difference = float((gcn(x, edge_index) - reference(gcn, x, edge_index)).abs().max())
        row = {"bench": "gcn_layers", "batch": b, "nodes": n, "pass": "forward+backward" if backward else "forward",
               "threads": torch.get_num_threads(), "pyg_s": round(pyg, 6), "dense_s": round(dense, 6),
               "speedup": round(pyg / dense, 2),
               "max_difference": difference}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    main()
