"""The per-package YAML files list exactly the parameters the nodes declare, with their
defaults, and every declared parameter has a description (ParameterDescriptor)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from ros_domain import set_ros_domain

REPO = Path(__file__).resolve().parents[1]
DOMAIN_ID = 79
NODES = {
    "sim_node": ("grasp_sim_node", "grasp_sim_node.sim_node", "SimNode"),
    "perception_node": (
        "grasp_perception_node",
        "grasp_perception_node.perception_node",
        "PerceptionNode",
    ),
    "policy_node": ("grasp_policy_node", "grasp_policy_node.policy_node", "PolicyNode"),
}
# parameters a package YAML may leave out: rclpy's own, and the baseline's (BaselineParams
# defaults, which baseline_search owns)
IMPLICIT = {
    "use_sim_time",
    "start_type_description_service",
    "scripted_threshold",
    "scripted_torque",
}


@pytest.fixture(scope="module")
def context():
    import rclpy
    from rclpy.context import Context

    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, DOMAIN_ID)
        ctx = Context()
        rclpy.init(
            context=ctx,
            domain_id=DOMAIN_ID,
            signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
        )
        yield ctx
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("name", list(NODES))
def test_package_yaml_matches_the_declared_defaults(context, name: str) -> None:
    import importlib

    from rclpy.parameter import Parameter

    pkg, module, cls = NODES[name]
    doc = yaml.safe_load((REPO / "src" / pkg / "config" / f"{name}.yaml").read_text())
    listed = doc[name]["ros__parameters"]
    overrides = [Parameter("policy", value="scripted")] if name == "policy_node" else []
    node = getattr(importlib.import_module(module), cls)(
        context=context, parameter_overrides=overrides
    )
    try:
        declared = {n: node.get_parameter(n).value for n in node._parameters}
        described = {n: node.describe_parameter(n).description for n in node._parameters}
    finally:
        if hasattr(node, "close"):
            node.close()
        node.destroy_node()
    missing = sorted(set(declared) - set(listed) - IMPLICIT)
    unknown = sorted(set(listed) - set(declared))
    assert not missing and not unknown, f"not in the YAML: {missing}; not declared: {unknown}"
    for key, value in listed.items():
        want = "scripted" if key == "policy" and overrides else value
        if key != "use_sim_time":
            assert declared[key] == want, (key, declared[key], value)
    for key in set(declared) - {"use_sim_time", "start_type_description_service"}:
        assert described[key], f"{name}: parameter {key} has no description"


def test_stack_yaml_names_only_declared_parameters() -> None:
    doc = yaml.safe_load((REPO / "src" / "grasp_bringup" / "config" / "stack.yaml").read_text())
    assert set(doc) == set(NODES)
    for name, (pkg, _, _) in NODES.items():
        own = yaml.safe_load((REPO / "src" / pkg / "config" / f"{name}.yaml").read_text())
        allowed = set(own[name]["ros__parameters"]) | IMPLICIT
        extra = set(doc[name]["ros__parameters"]) - allowed
        assert not extra, f"stack.yaml sets unknown {name} parameters {sorted(extra)}"
