"""DETE (Eqs. 2-6) and expert growth: the properties that limit interference between skills."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch.nn import functional as F

from train.config import DataConfig, ModelConfig, TrainConfig
from train.model import PolicySpec, SCEPolicy
from train.model.adapters import ExpertPool
from train.model.dete import DETE

DIM, COND, RANK = 16, 24, 4


def _pool(experts: int) -> ExpertPool:
    torch.manual_seed(0)
    pool = ExpertPool(DIM, RANK, experts)
    for param in pool.parameters():  # trained-looking weights (the up projection starts at 0)
        torch.nn.init.normal_(param, std=0.3)
    return pool


def _naive(pool: ExpertPool, y: torch.Tensor, k: int) -> torch.Tensor:
    down = torch.cat(list(pool.down))[k]
    up = torch.cat(list(pool.up))[k]
    hidden = F.relu(y @ down + torch.cat(list(pool.down_bias))[k])
    return hidden @ up + torch.cat(list(pool.up_bias))[k]


def test_hard_routing_runs_each_sample_through_its_expert_only() -> None:
    pool = _pool(3)
    y = torch.randn(5, 7, DIM)
    route = torch.tensor([0, 2, 1, 2, 0])
    out = pool.routed(y, route)
    for b in range(5):
        torch.testing.assert_close(out[b], _naive(pool, y[b], int(route[b])))


def test_transition_mixture_is_the_weighted_sum_of_every_expert() -> None:
    pool = _pool(3)
    y = torch.randn(4, 6, DIM)
    weights = torch.softmax(torch.randn(4, 3), -1)
    out = pool.mixture(y, weights)
    for b in range(4):
        expected = sum(weights[b, j] * _naive(pool, y[b], j) for j in range(3))
        torch.testing.assert_close(out[b], expected)


def test_old_skill_expert_output_unchanged_by_growth() -> None:
    layer = _trained_dete()
    y = torch.randn(6, 5, DIM)
    route = torch.tensor([0, 1, 2, 1, 0, 2])
    before = layer.execution.routed(y, route).clone()
    layer.grow(4)
    assert layer.execution.size == 7
    after = layer.execution.routed(y, route)
    assert torch.equal(before, after)


def _trained_dete() -> DETE:
    torch.manual_seed(0)
    layer = DETE(DIM, COND, RANK, transition_experts=2, skills=3)
    for param in layer.parameters():  # trained-looking weights (the up projections start at 0)
        torch.nn.init.normal_(param, std=0.3)
    return layer


def _policy(method: str, skills: int = 3, tasks: int = 2) -> SCEPolicy:
    config = TrainConfig(
        method=method,  # type: ignore[arg-type]
        data=DataConfig(chunk=4),
        model=ModelConfig(hidden=16, layers=2, heads=2, vision_channels=4, adapter_dim=4,
                          transition_experts=2),
    )
    torch.manual_seed(0)
    policy = SCEPolicy(PolicySpec.for_method(config, ("agentview",), 16, 15, 7))
    policy.grow(skills=skills, tasks=tasks)
    for param in policy.parameters():
        torch.nn.init.normal_(param, std=0.2)
    return policy


def _inputs(batch: int = 4) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(1)
    z = torch.randn(batch, 16, generator=g)
    e = torch.randn(batch, 16, generator=g)
    x = torch.randn(batch, 4, 7, generator=g)
    t = torch.rand(batch, generator=g)
    return z, e, x, t


def test_growth_keeps_every_old_parameter_bit_identical() -> None:
    policy = _policy("sce")
    before = {name: p.detach().clone() for name, p in policy.named_parameters()}
    identity = {name: p for name, p in policy.named_parameters()}
    new = policy.grow(skills=2)
    assert new and policy.spec.skills == 5 and policy.spec.skill_chunks == (3, 2)
    after = dict(policy.named_parameters())
    for name, value in before.items():
        assert after[name] is identity[name], name  # the very same tensor object
        assert torch.equal(after[name], value), name
    assert set(after) - set(before)  # the new experts are registered parameters


def test_execution_only_policy_output_unchanged_for_old_skills_after_growth() -> None:
    """w/o TEB the decoder's adapter is the routed execution expert alone: a sample routed to an
    old skill gets exactly the same velocity after experts for new skills are added."""
    policy = _policy("sce-no-teb").eval()
    z, e, x, t = _inputs()
    route = torch.tensor([0, 2, 1, 0])
    probs = torch.softmax(policy.skill_logits(z, e), -1)  # type: ignore[arg-type]
    before, _, _, _ = policy.velocity(z, e, x, t, probs, route)
    policy.grow(skills=3)
    probs = torch.softmax(policy.skill_logits(z, e), -1)  # type: ignore[arg-type]
    after, _, _, _ = policy.velocity(z, e, x, t, probs, route)
    assert torch.equal(before, after)


def test_optimizer_built_after_growth_trains_the_new_experts() -> None:
    policy = _policy("sce")
    policy.grow(skills=1)
    new_up = policy.adapters[0].execution.up[-1]
    start = new_up.detach().clone()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-2)
    from train.model import Batch

    batch = Batch(
        images=torch.rand(4, 1, 3, 16, 16), state=torch.randn(4, 15), instructions=["lift"] * 4,
        actions=torch.randn(4, 4, 7), mask=torch.ones(4, 4),
        skill=torch.tensor([3, 3, 0, 1]), task=torch.zeros(4, dtype=torch.long),
    )
    policy.loss(batch, torch.randn(4, 4, 7), torch.rand(4), 0.1)["loss"].backward()
    optimizer.step()
    assert not torch.equal(start, new_up.detach())


def test_alpha_is_a_probability_and_the_ablations_fix_it() -> None:
    z, e, x, t = _inputs()
    route = torch.tensor([0, 1, 2, 0])
    for method, expected in (("sce", None), ("sce-no-teb", 1.0), ("sce-no-eeb", 0.0)):
        policy = _policy(method)
        probs = torch.softmax(policy.skill_logits(z, e), -1)  # type: ignore[arg-type]
        _, hidden, alpha, _ = policy.velocity(z, e, x, t, probs, route)
        assert alpha is not None and alpha.shape == (4, 2)
        assert hidden.shape == (4, 4, 16)
        if expected is None:
            assert ((alpha > 0) & (alpha < 1)).all()
        else:
            assert torch.equal(alpha, torch.full_like(alpha, expected))


def test_checkpoint_spec_rebuilds_the_grown_shapes() -> None:
    policy = _policy("sce")
    policy.grow(skills=2)
    rebuilt = SCEPolicy(PolicySpec.from_json(policy.spec.to_json()))
    rebuilt.load_state_dict(policy.state_dict())  # strict: every chunk has a partner
    assert rebuilt.spec == policy.spec


def test_task_moe_routes_by_task_and_has_dete_sized_adapters() -> None:
    moe, sce = _policy("task-moe"), _policy("sce")
    assert moe.adapters[0].experts.bottleneck == sce.adapters[0].execution.bottleneck
    z, e, x, t = _inputs()
    a, _, _, _ = moe.velocity(z, e, x, t, None, torch.tensor([0, 0, 0, 0]))
    b, _, _, _ = moe.velocity(z, e, x, t, None, torch.tensor([1, 1, 1, 1]))
    assert not torch.allclose(a, b)


@pytest.mark.parametrize("method", ["sequential", "er", "multitask"])
def test_plain_methods_have_no_adapters(method: str) -> None:
    policy = _policy(method)
    assert len(policy.adapters) == 0 and policy.skill_head is None
    assert dataclasses.asdict(policy.spec)["adapter"] == "none"


def test_soft_execution_routing_is_the_probability_weighted_sum_of_experts() -> None:
    layer = _trained_dete()
    y, c = torch.randn(4, 5, DIM), torch.randn(4, COND)
    one_hot = F.one_hot(torch.tensor([0, 2, 1, 2]), 3).float()
    hard, _, _ = layer(y, c, one_hot, torch.tensor([0, 2, 1, 2]))
    soft, _, _ = layer(y, c, one_hot, None)
    torch.testing.assert_close(soft, hard)  # a certain skill head routes as hard routing does
    p = torch.softmax(torch.randn(4, 3), -1)
    mixed, alpha, _ = layer(y, c, p, None)
    h = layer.router(c) + layer.w_p(p)
    u = torch.softmax(layer.w_u(h), -1)
    a = alpha[:, None, None]
    expected = a * layer.execution.mixture(y, p) + (1 - a) * layer.transition.mixture(y, u)
    torch.testing.assert_close(mixed, expected)


def test_soft_routing_policy_samples_differ_from_hard_only_through_the_routing() -> None:
    hard = _policy("sce").eval()
    soft = _policy("sce").eval()
    soft.spec = dataclasses.replace(
        soft.spec, model=dataclasses.replace(soft.spec.model, execution_routing="soft")
    )
    images, state = torch.rand(4, 1, 3, 16, 16), torch.randn(4, 15)
    task, noise = torch.zeros(4, dtype=torch.long), torch.randn(4, 4, 7)
    a, features = hard.sample(images, state, ["lift"] * 4, task, noise)
    b, _ = soft.sample(images, state, ["lift"] * 4, task, noise)
    assert not torch.allclose(a, b)
    assert features.skill_probs is not None and features.skill_probs.shape == (4, 3)


def test_a_given_skill_replaces_the_heads_prediction_and_keeps_its_p() -> None:
    policy = _policy("sce").eval()
    images, state = torch.rand(4, 1, 3, 16, 16), torch.randn(4, 15)
    task, noise = torch.zeros(4, dtype=torch.long), torch.randn(4, 4, 7)
    skill = torch.tensor([2, 0, 1, 2])
    told, features = policy.sample(images, state, ["lift"] * 4, task, noise, skill=skill)
    _, own = policy.sample(images, state, ["lift"] * 4, task, noise)
    assert features.skill_probs is not None and own.skill_probs is not None
    torch.testing.assert_close(features.skill_probs, own.skill_probs)  # the head's p, reported
    # A head certain of `skill` samples what the given skill does.
    policy.skill_logits = lambda z, e: 1e4 * F.one_hot(skill, 3).float()  # type: ignore[method-assign]
    certain, _ = policy.sample(images, state, ["lift"] * 4, task, noise)
    torch.testing.assert_close(told, certain)
    assert not torch.allclose(told, policy.sample(  # another skill, another chunk
        images, state, ["lift"] * 4, task, noise, skill=torch.tensor([0, 1, 2, 0]))[0])


def test_execution_routing_is_validated() -> None:
    with pytest.raises(Exception, match="execution_routing"):
        ModelConfig(execution_routing="argmax")  # type: ignore[arg-type]


def _routing_batch(skill: list[int]) -> object:
    from train.model import Batch

    n = len(skill)
    torch.manual_seed(1)
    return Batch(
        images=torch.rand(n, 1, 3, 16, 16), state=torch.randn(n, 15), instructions=["lift"] * n,
        actions=torch.randn(n, 4, 7), mask=torch.ones(n, 4),
        skill=torch.tensor(skill), task=torch.zeros(n, dtype=torch.long),
    )


def _experts_trained(
    policy: SCEPolicy, batch: object, label_route: torch.Tensor | None
) -> set[int]:
    """Execution experts of the first block that the flow loss sends gradient to."""
    policy.zero_grad()
    policy.loss(batch, torch.randn(4, 4, 7), torch.rand(4), 0.0, label_route)[  # type: ignore[arg-type]
        "loss"
    ].backward()
    grad = policy.adapters[0].execution.up_bias[0].grad
    assert grad is not None
    return {k for k in range(grad.shape[0]) if grad[k].abs().sum() > 0}


def test_each_training_route_sends_a_sample_to_the_expert_it_names() -> None:
    policy = _policy("sce")
    batch = _routing_batch([0, 0, 0, 0])
    z, e = policy.condition(batch.images, batch.state, batch.instructions)  # type: ignore[attr-defined]
    predicted = set(policy.skill_logits(z, e).argmax(-1).tolist())  # type: ignore[union-attr]
    assert _experts_trained(policy, batch, None) == {0}  # "label": teacher forcing
    assert _experts_trained(policy, batch, torch.ones(4, dtype=torch.bool)) == {0}
    assert _experts_trained(policy, batch, torch.zeros(4, dtype=torch.bool)) == predicted
    mixed = torch.tensor([True, True, False, False])
    first_two = set(policy.skill_logits(z, e)[2:].argmax(-1).tolist())  # type: ignore[index,union-attr]
    assert _experts_trained(policy, batch, mixed) == {0} | first_two


def test_training_route_options_choose_label_prediction_or_a_schedule() -> None:
    import numpy as np

    from train.trainer import _label_route

    def config(routing: str) -> TrainConfig:
        model = dataclasses.replace(TrainConfig().model, train_routing=routing)  # type: ignore[arg-type]
        return dataclasses.replace(TrainConfig(), model=model)

    assert _label_route(config("label"), 0, 1, 5, 100, 8) is None
    assert not _label_route(config("predicted"), 0, 1, 5, 100, 8).any()  # type: ignore[union-attr]
    schedule = config("schedule")
    assert _label_route(schedule, 0, 1, 0, 100, 512).all()  # type: ignore[union-attr]
    assert not _label_route(schedule, 0, 1, 99, 100, 512).any()  # type: ignore[union-attr]
    half = _label_route(schedule, 0, 1, 50, 101, 4000)
    assert half is not None and abs(half.mean() - 0.5) < 0.03
    again = _label_route(schedule, 0, 1, 50, 101, 4000)
    assert np.array_equal(half, again)  # a function of (seed, stage, step): resumes exactly


@pytest.mark.parametrize("detach", [False, True])
def test_detached_skill_probs_keep_the_flow_loss_out_of_the_skill_head(detach: bool) -> None:
    policy = _policy("sce")
    policy.spec = dataclasses.replace(
        policy.spec, model=dataclasses.replace(policy.spec.model, detach_skill_probs=detach)
    )
    for adapter in policy.adapters:  # W_p nonzero, so p reaches the decoder's output
        for param in adapter.w_p.parameters():
            torch.nn.init.normal_(param, std=0.5)
    batch = _routing_batch([0, 1, 2, 0])
    policy.zero_grad()
    policy.loss(batch, torch.randn(4, 4, 7), torch.rand(4), 0.0)["loss"].backward()  # type: ignore[arg-type]
    assert policy.skill_head is not None
    grads = [p.grad for p in policy.skill_head.parameters()]
    reached = any(g is not None and g.abs().sum() > 0 for g in grads)
    assert reached == (not detach)


def test_transition_share_is_the_normalised_contribution_of_the_transition_branch() -> None:
    layer = _trained_dete()
    y, c = torch.randn(4, 5, DIM), torch.randn(4, COND)
    p = torch.softmax(torch.randn(4, 3), -1)
    route = torch.tensor([0, 2, 1, 2])
    _, alpha, share = layer(y, c, p, route, measure=True)
    h = layer.router(c) + layer.w_p(p)
    tr = layer.transition.mixture(y, torch.softmax(layer.w_u(h), -1))
    exe = layer.execution.routed(y, route)
    for b in range(4):  # Sec. 4.5: (1-a)|dy_tr| / (a|dy_exe| + (1-a)|dy_tr|)
        a = alpha[b]
        expected = (1 - a) * tr[b].norm() / (a * exe[b].norm() + (1 - a) * tr[b].norm())
        torch.testing.assert_close(share[b], expected)  # type: ignore[index]
    assert layer(y, c, p, route)[2] is None  # measured only when asked (not in training)
