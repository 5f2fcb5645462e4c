import torch

from copskin.rl.history import HistoryWrapper


def test_stacking_shifts_and_refills_at_resets(drop_task):
    env = drop_task(num_envs=3, episode_s=0.5)  # 10 control steps per episode
    D = env.obs_dims["actor"]
    w = HistoryWrapper(env, 4)
    o = w.get_observations()
    assert o["actor"].shape == (3, 4 * D) and o["critic"].shape == (3, 4 * env.obs_dims["critic"])
    # at the start every slot holds the first observation
    assert torch.equal(o["actor"].view(3, 4, D), env.get_observations()["actor"].unsqueeze(1).expand(3, 4, D))
    raw = [env.get_observations()["actor"].clone()]
    gen = torch.Generator().manual_seed(0)
    saw_reset = False
    for t in range(14):
        a = torch.rand(3, 16, generator=gen) * 2 - 1
        o, _, dones, _ = w.step(a)
        raw.append(env.get_observations()["actor"].clone())
        s = o["actor"].view(3, 4, D)
        assert torch.equal(s[:, -1], raw[-1])
        for e in range(3):
            if dones[e]:
                saw_reset = True
                assert torch.equal(s[e], raw[-1][e].expand(4, D))
            elif t >= 3 and env.episode_length_buf[e] >= 3:
                # slot k holds the observation of step t+1-(3-k)
                for k in range(4):
                    assert torch.equal(s[e, k], raw[len(raw) - 4 + k][e])
    assert saw_reset


def test_forwards_the_vecenv_attributes(drop_task):
    env = drop_task(num_envs=2)
    w = HistoryWrapper(env, 3)
    assert (w.num_envs, w.num_actions, w.max_episode_length) == (2, 16, env.max_episode_length)
    w.episode_length_buf = torch.tensor([1, 2])
    assert env.episode_length_buf.tolist() == [1, 2]
    assert w.layout(["a", "b"]) == ["t-2/a", "t-2/b", "t-1/a", "t-1/b", "t-0/a", "t-0/b"]
