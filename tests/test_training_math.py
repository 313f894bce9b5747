import torch

from gpg_core.rewards import RewardWeights, discounted_returns, shared_reward
from gpg_core.training import TrainConfig, advantages, clipped_surrogate_loss


def test_discounted_returns_by_hand():
    rewards = torch.tensor([[1.0], [0.0], [2.0]])
    returns = discounted_returns(rewards, gamma=0.5)
    assert torch.allclose(returns[:, 0], torch.tensor([1.0 + 0.25 * 2.0, 0.5 * 2.0, 2.0]))


def test_leave_one_out_baseline_compares_rollouts_of_the_same_scenario():
    # Two scenarios x two rollouts: a hard one (returns -10, -12) and an easy one (-1, -3).
    returns = torch.tensor([[-10.0, -12.0, -1.0, -3.0]])
    advantage = advantages(returns, "baseline", repeats=2)
    assert advantage[0, 0] > 0 and advantage[0, 2] > 0  # the better rollout of each scenario is favoured
    assert torch.allclose(advantage[0, 0], advantage[0, 2])  # whatever the scenario's difficulty
    assert torch.equal(advantages(returns, "paper", repeats=2), returns)


def test_shared_reward_terms_by_hand():
    positions = torch.tensor([[[0.0, 0.0], [0.1, 0.0], [5.0, 0.0]]], dtype=torch.float64)  # robots 0 and 1 collide
    goals = torch.tensor([[[0.0, 0.0], [3.0, 0.0], [5.0, 0.05]]], dtype=torch.float64)
    obstacles = torch.zeros(1, 0, 3, dtype=torch.float64)
    # nearest-robot distances of the goals: 0, 2, 0.05 -> max 2, mean 0.6833; covered: goals 0 and 2
    plain = shared_reward(RewardWeights(goal=1.0, collision=2.0), positions, goals, obstacles, robot_radius=0.1)
    assert torch.allclose(plain, torch.tensor([-2.0 - 2.0], dtype=torch.float64))
    shaped = shared_reward(RewardWeights(goal=1.0, collision=2.0, mean_goal=1.0, coverage=3.0), positions, goals,
                           obstacles, robot_radius=0.1)
    assert torch.allclose(shaped, plain - 2.05 / 3 + 3.0 * 2 / 3)


def test_paper_variant_drops_the_extra_reward_terms():
    weights = TrainConfig(algo="paper").reward_weights()
    assert weights.mean_goal == 0.0 and weights.coverage == 0.0


def test_clipped_surrogate_ignores_ratios_beyond_the_clip():
    old = torch.zeros(1, 1, 1)
    advantage = torch.ones(1, 1)
    far = torch.full((1, 1, 1), 1.0, requires_grad=True)  # ratio e > 1.2: clipped, no gradient
    clipped_surrogate_loss(far, old, advantage, clip=0.2).backward()
    assert far.grad.abs().sum() == 0
    near = torch.zeros(1, 1, 1, requires_grad=True)
    clipped_surrogate_loss(near, old, advantage, clip=0.2).backward()
    assert near.grad.item() < 0  # raising the likelihood of a good action lowers the loss
