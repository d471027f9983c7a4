"""PPO held near the policy it started from: a KL penalty to a frozen anchor.

Fine-tuning a cloned guide with PPO can erase what the clone learned (in
the grid, 601 k PPO turns took a clone from 93.64 to 88.50 % on layout_1,
see the README). :class:`AnchoredPPO` adds to PPO's loss

    anchor_kl_coef * mean over the minibatch of KL(anchor(s) || policy(s))

where the anchor is a frozen copy of the policy as RL begins (after the
``[pretrain]`` cloning, or the recipe's ``init_policy``), evaluated on the
rollout's own states. It is the behaviour-cloning term of Phasic Policy
Gradient (Cobbe et al. 2021) against a fixed target, and the KL-to-reference
penalty of RL fine-tuning: the gradient pulls the action probabilities back
toward the anchor's in every state the policy visits, as strongly as
``anchor_kl_coef`` says against the advantage term (PPO's advantages are
normalised, so the coefficient is on the scale of the policy loss).

Everything else is Stable-Baselines3 2.9's ``PPO.train`` unchanged (the loop
below follows it line for line); the run's ``progress.csv`` gains
``train/anchor_kl``. The anchor is not saved in the policy zip (it is the
run's ``anchor.zip``), so ``PPO.load`` loads the result as a plain PPO.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F


def action_distribution(policy: ActorCriticPolicy, observations: th.Tensor) -> th.distributions.Distribution:
    """The torch distribution of ``policy``'s actions in ``observations`` (its actor only, not the critic)."""
    features = BasePolicy.extract_features(policy, observations, policy.pi_features_extractor)  # as get_distribution
    return policy._get_action_dist_from_latent(policy.mlp_extractor.forward_actor(features)).distribution


def anchor_kl(anchor: ActorCriticPolicy, current: th.distributions.Distribution,
              observations: th.Tensor) -> th.Tensor:
    """Per-state ``KL(anchor || current)``, ``current`` the action distribution of the policy in ``observations``.

    The gradient flows into ``current`` only.
    """
    with th.no_grad():
        reference = action_distribution(anchor, observations)
    kl = th.distributions.kl_divergence(reference, current)
    return kl.sum(dim=-1) if kl.ndim > 1 else kl


class AnchoredPPO(PPO):
    """PPO with ``anchor_kl_coef * KL(anchor || policy)`` in its loss (see the module docs).

    Args:
        *args: As :class:`stable_baselines3.PPO`.
        anchor_kl_coef: Weight of the KL term (> 0 to have an effect).
        **kwargs: As :class:`stable_baselines3.PPO`.
    """

    def __init__(self, *args: Any, anchor_kl_coef: float = 0.0, **kwargs: Any) -> None:
        self.anchor_kl_coef = float(anchor_kl_coef)
        self.anchor: ActorCriticPolicy | None = None
        super().__init__(*args, **kwargs)

    def set_anchor(self, weights: dict[str, th.Tensor] | None = None) -> None:
        """Freeze a copy of the current policy, or of the policy with ``weights``, as the anchor.

        Args:
            weights: A state dict of the policy (a resumed run's ``anchor.zip``); None: the
                current weights (call when RL begins).
        """
        anchor = copy.deepcopy(self.policy)
        if weights is not None:
            anchor.load_state_dict(weights)
        anchor.set_training_mode(False)
        for parameter in anchor.parameters():
            parameter.requires_grad_(False)
        self.anchor = anchor

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "anchor"]

    def train(self) -> None:
        """One PPO update on the rollout buffer, with the anchor term (SB3 2.9 ``PPO.train`` otherwise)."""
        if self.anchor is None:
            raise RuntimeError("AnchoredPPO.train: no anchor; call set_anchor() before learning")
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf = (self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]
                         if self.clip_range_vf is not None else None)
        entropy_losses, pg_losses, value_losses, clip_fractions, anchor_kls = [], [], [], [], []
        approx_kl_divs: list[float] = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = rollout_data.actions.long().flatten()
                # SB3's policy.evaluate_actions, keeping the distribution for the anchor term
                features = self.policy.extract_features(rollout_data.observations)
                if self.policy.share_features_extractor:
                    latent_pi, latent_vf = self.policy.mlp_extractor(features)
                else:
                    latent_pi = self.policy.mlp_extractor.forward_actor(features[0])
                    latent_vf = self.policy.mlp_extractor.forward_critic(features[1])
                distribution = self.policy._get_action_dist_from_latent(latent_pi)
                log_prob = distribution.log_prob(actions)
                values = self.policy.value_net(latent_vf).flatten()
                entropy = distribution.entropy()
                advantages = rollout_data.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = th.exp(log_prob - rollout_data.old_log_prob)
                policy_loss = -th.min(advantages * ratio,
                                      advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)).mean()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                if clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = rollout_data.old_values + th.clamp(values - rollout_data.old_values,
                                                                     -clip_range_vf, clip_range_vf)
                value_loss = F.mse_loss(rollout_data.returns, values_pred)
                value_losses.append(value_loss.item())
                entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())
                kl_to_anchor = anchor_kl(self.anchor, distribution.distribution, rollout_data.observations).mean()
                anchor_kls.append(kl_to_anchor.item())
                loss = (policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                        + self.anchor_kl_coef * kl_to_anchor)
                with th.no_grad():
                    log_ratio = log_prob - rollout_data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/anchor_kl", np.mean(anchor_kls))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
