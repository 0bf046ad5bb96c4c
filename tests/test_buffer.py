"""ReplayBuffer: growth and the checkpoint round trip."""
import torch

from pets_torch.buffer import ReplayBuffer


def test_replay_buffer_state_round_trip():
    buf = ReplayBuffer(3, 2, capacity=4)
    rng = torch.Generator().manual_seed(0)
    rows = [(torch.rand(3, generator=rng).numpy(), torch.rand(2, generator=rng).numpy(),
             torch.rand(3, generator=rng).numpy()) for _ in range(9)]  # grows twice
    for r in rows:
        buf.add(*r)
    again = ReplayBuffer.from_state(buf.state())
    assert len(again) == len(buf) == 9
    for a, b in zip(buf.tensors(), again.tensors()):
        assert torch.equal(a, b)
    again.add(*rows[0])
    assert len(again) == 10
