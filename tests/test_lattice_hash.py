"""Change detector: the bytes of lattice runs made by the kernels as they were before
they were made faster.

The expected hashes were taken from the code's own output (they are not an
independent truth), with the kernels of the commit before the speed work: any
change of the rules, of the order of random draws or of the candidate lists
changes them.  Such a change must come with a lattice kernel version recorded in
``run.json`` (so that older runs cannot be resumed) and a statistical comparison.
"""
from __future__ import annotations

import hashlib

import numpy as np
import pytest
from conftest import kernel_columns_digest

from comparison.runs.driver import run
from comparison.runs.io import read_events
from pseudo.lattice import LatticePile

#: sha256 of the event table's engine columns (``conftest.kernel_columns_digest``) and of
#: the final snapshot of a 2000-event run, L = 30, N = 600, seed 1, default options.
#: The column hashes were taken from the same old-kernel runs whose table files hashed
#: to 641998bd... (lattice-a) and d7bf1ce7... (lattice-b), the hashes pinned first.
RUN_HASHES = {
    "lattice-a": {
        "columns": "16f177fd9233eaef7baea60efe608b00a447594bd1e42bab2f3e4a33e22ccb34",
        "snapshots/event-0002000.npz":
            "4588f42122fc1fd5fe6e3e2fb5e6f94bea54393a32ef89b4c92dc7168acd143e",
    },
    "lattice-b": {
        "columns": "7a4ff227803ca274e83754e5a61bd1a5a20618921162108acb99c1825c2aa341",
        "snapshots/event-0002000.npz":
            "ffb54dc4fc164e819b2ba1c786ac891c766580ffa0d910c83030246ff28437d3",
    },
}

#: sha256 of every event (see ``_event_digest``) of 300 avalanches of a pile of
#: N = 300, L = 20, seed 7, per (model, update order, examine, removal, deposition).
EVENT_HASHES = {
    ("A", "random", "neighbours", "floor", "model"):
        "19334ab4e88739fba1e25c5be18b856b2ef7540cff444c5937286e913f013f6f",
    ("A", "random", "neighbours", "floor", "restructuring"):
        "10f2abb3737d6d17b2e17256dd595d171b106d3741e0489dbdb0b4113ae605a3",
    ("A", "random", "neighbours", "column", "model"):
        "40d2d437ace903b03376bc4226a93859f944af9da575bc0a713467d78a1c4420",
    ("A", "random", "neighbours", "column", "restructuring"):
        "2502685e3a3b032409b7c3472e246272cfec6f9fc35f48717469724281a46faf",
    ("A", "sweep", "neighbours", "floor", "model"):
        "adac4914f728c5f2f40c6ba4d17095956eb10c9f87de55638886dcc49bc1da6c",
    ("A", "sweep", "neighbours", "floor", "restructuring"):
        "9d707f307442fd48b995ba4345ec80de07601548d5ab0f01ad02cec55c1a8275",
    ("A", "sweep", "neighbours", "column", "model"):
        "4382ffa54bcd87f0edeb2f5866b60e059f75d533f7ae3ebfb232f4ac0e14fa30",
    ("A", "sweep", "neighbours", "column", "restructuring"):
        "fa0a146ea70e8c76c28d360712aee08b260dc5354c31ca71501426fedeea8b5b",
    ("A", "sweep-down", "neighbours", "floor", "model"):
        "68164829de7cd72f5cca0aa8cb09f448f52cb2ef934c66a7fed086d1a4cd9523",
    ("A", "sweep-down", "neighbours", "floor", "restructuring"):
        "9537f98d324ea476ec2cd8ff7ee0a3391d065057df6a6f6bbc53250673755682",
    ("A", "sweep-down", "neighbours", "column", "model"):
        "057fb822b69ba3d5f0f83020fea3469c1e7eb4c5a47268ee33bfaa64b4945d84",
    ("A", "sweep-down", "neighbours", "column", "restructuring"):
        "f39cc2c9c9e129914fcbf938e658b75f9d39d4f5deb7c43ad8fa2aa553c9afcb",
    ("A", "parallel", "neighbours", "floor", "model"):
        "3d7f87386c759d27b250fea375fa6a65062f2730939eb218962481e50a502bc8",
    ("A", "parallel", "neighbours", "floor", "restructuring"):
        "f621b57ae45ca0a3046f38ca01e9a4d66c98b3c528a5b1688f9a0be3a93716a5",
    ("A", "parallel", "neighbours", "column", "model"):
        "78f6aa3475070874a1793140977f1409209e1df092989e66d8ed1a44af179d37",
    ("A", "parallel", "neighbours", "column", "restructuring"):
        "1348cdaebf86445687bc39b056da3758f4a2a89a195caf2fc43be2a1319dd0cf",
    ("A", "queue", "neighbours", "floor", "model"):
        "53b93d0fdb0e739669b08c0ab891843bc990efa158fdeb2043304f4b12b36498",
    ("A", "queue", "neighbours", "floor", "restructuring"):
        "2c0f1cb016d7001148a32b6482de02e0ff97e37186108506f87ec207a28f0b4f",
    ("A", "queue", "neighbours", "column", "model"):
        "3871db769e3102f56893b7c90eb2ab4051e9fcfd507c5d3544b2ff62e1d2c23e",
    ("A", "queue", "neighbours", "column", "restructuring"):
        "4eedb29d53ddf92d682c4f7912bc5a36f947aa53416614f9101569c0dbf42e74",
    ("A", "random", "all", "floor", "model"):
        "8389efb8dd7369db31d06823c7f5898042f23df7b8107ccee0f93b6875b67c0f",
    ("A", "random", "all", "floor", "restructuring"):
        "1ff7cd720bbcfae27536a2534629651c556a4f358bf3880a6f962b573f0ef509",
    ("A", "random", "all", "column", "model"):
        "9985bb9ae0ee6d2469567191fb1058361a28b6b9d690be90fd0aad34366a3b7e",
    ("A", "random", "all", "column", "restructuring"):
        "4a6eb2f32480f914f04f051a91c33202367d0a550a1d4fb1f1f04655b155139f",
    ("A", "sweep", "all", "floor", "model"):
        "09f75bacaa8e1dfa64eb3507e9b61e60b96d835d1d6e462f093fd9992e736d99",
    ("A", "sweep", "all", "floor", "restructuring"):
        "89a3ef20eb162b68ba163fe185b9cab46a822f157e46a4b45e7f946738f8447a",
    ("A", "sweep", "all", "column", "model"):
        "8e9e6fd2641932284105bb8ab0d1cc58bd0c08f2a8183ead42a20813c62bf2fd",
    ("A", "sweep", "all", "column", "restructuring"):
        "1ac4bff4ad89c7124a6c194b0d0eaa2bbb042e60e1e6dd0e3ae82a8ee99b2968",
    ("A", "sweep-down", "all", "floor", "model"):
        "68164829de7cd72f5cca0aa8cb09f448f52cb2ef934c66a7fed086d1a4cd9523",
    ("A", "sweep-down", "all", "floor", "restructuring"):
        "9537f98d324ea476ec2cd8ff7ee0a3391d065057df6a6f6bbc53250673755682",
    ("A", "sweep-down", "all", "column", "model"):
        "057fb822b69ba3d5f0f83020fea3469c1e7eb4c5a47268ee33bfaa64b4945d84",
    ("A", "sweep-down", "all", "column", "restructuring"):
        "f39cc2c9c9e129914fcbf938e658b75f9d39d4f5deb7c43ad8fa2aa553c9afcb",
    ("A", "parallel", "all", "floor", "model"):
        "3d7f87386c759d27b250fea375fa6a65062f2730939eb218962481e50a502bc8",
    ("A", "parallel", "all", "floor", "restructuring"):
        "f621b57ae45ca0a3046f38ca01e9a4d66c98b3c528a5b1688f9a0be3a93716a5",
    ("A", "parallel", "all", "column", "model"):
        "78f6aa3475070874a1793140977f1409209e1df092989e66d8ed1a44af179d37",
    ("A", "parallel", "all", "column", "restructuring"):
        "1348cdaebf86445687bc39b056da3758f4a2a89a195caf2fc43be2a1319dd0cf",
    ("B", "random", "neighbours", "floor", "model"):
        "cc41c47d6518a02d7113b5518c02aae4208b90823a9b4464312aacd3e55856ee",
    ("B", "random", "neighbours", "floor", "restructuring"):
        "e5e5fca1ce0e4121be99fbbfa99643904cd565b4a1c2676618086b369ca276b8",
    ("B", "random", "neighbours", "column", "model"):
        "606913bb70246ae27261f22f4ba41d2894621a084574a1a21d77f7e7491eeb94",
    ("B", "random", "neighbours", "column", "restructuring"):
        "5ef09c23f5989e50e48c72e9e433afdb49d00c78841238149fee7bb8b5399ae4",
    ("B", "sweep", "neighbours", "floor", "model"):
        "b3b8668e5d0f6c54138c5a52ed6646b6091b02815b9e13563243f2eeac093f23",
    ("B", "sweep", "neighbours", "floor", "restructuring"):
        "0156d0d542d4717265a4d28cf6f106596fd6d4407708c88cab2882c51744301d",
    ("B", "sweep", "neighbours", "column", "model"):
        "305ffbf9f50cd6f41406a9dab8d247d83bc1de0defe5efab69dd34bd30a26afd",
    ("B", "sweep", "neighbours", "column", "restructuring"):
        "8047146765e6fb97693f41173b67477c4f28ae254b89cf68a2685e342f7f2fc3",
    ("B", "sweep-down", "neighbours", "floor", "model"):
        "7c91cc83dd7b25c532647ad2c86eb2dc7b0950c25c0e10210d86c5491ed30fff",
    ("B", "sweep-down", "neighbours", "floor", "restructuring"):
        "90522a9420445485ba16628de41fa206adbdc9b69bf1c1a40a452a4515a53e98",
    ("B", "sweep-down", "neighbours", "column", "model"):
        "1ab8a4ae139836bc349d7f02aae1ef985cb9b39e8a4adca782f41e99c10b0a7d",
    ("B", "sweep-down", "neighbours", "column", "restructuring"):
        "5ec703755eb55df4d2eda70d7d566d1fdb11b167cc23cf04a4eab87d76e01c1e",
    ("B", "parallel", "neighbours", "floor", "model"):
        "d6ec20573865603b49a6c4ffc5d35851464369bd6ff2b79cc137b28d862e3dd7",
    ("B", "parallel", "neighbours", "floor", "restructuring"):
        "afcb13a02dceaee5fb05040deb4c6bfd2ea4d7f347939f903b4492f0c6c868bb",
    ("B", "parallel", "neighbours", "column", "model"):
        "2cd78f81cffbb96214019264b6e364f1633bec2177b27678ddf5a908f833dfe8",
    ("B", "parallel", "neighbours", "column", "restructuring"):
        "068bef1ba140ba264785e53b5f9de62120aa6403eaca985fadd97b5cfc799c31",
    ("B", "queue", "neighbours", "floor", "model"):
        "d784a772ce83eba338a1dc73216f77f2db28a2083fe955dcb0e718fd17c38125",
    ("B", "queue", "neighbours", "floor", "restructuring"):
        "fcfbbe452f61c34880cffa022557e6ff50f14b3a7374bc59d1e3e36dfce496c3",
    ("B", "queue", "neighbours", "column", "model"):
        "61cd665177d4a5db10160e78967e1dc44896d1c652c66e54a7666bc2183583b1",
    ("B", "queue", "neighbours", "column", "restructuring"):
        "60240d35a010cba65b6e4224cd29f8e787e3c57ed88704d49c4dd0520da95708",
    ("B", "random", "all", "floor", "model"):
        "af231926590a21e3c541a2aa4e3fa748095d4b398bf04dfac4ba2404f6dd1781",
    ("B", "random", "all", "floor", "restructuring"):
        "48045147b9cdecc9cc484fe50f1d13ca92fb5d6b38bf098df3c5cb7ec7c556da",
    ("B", "random", "all", "column", "model"):
        "92f67abb95933ba6ab152a14ec1649f5e6ebc1701974d0aaf79f85fe91c3ecff",
    ("B", "random", "all", "column", "restructuring"):
        "c85481d2587245a4ca51f162a1dad8797f7c9c8776636dfc729e260a2928b22d",
    ("B", "sweep", "all", "floor", "model"):
        "bc9e577c02c66b428380fe94e6ae1de13a60375b6896bff05df214e50e49643c",
    ("B", "sweep", "all", "floor", "restructuring"):
        "30d37caa83093132eedfa037351b980a7fb3b96d929c6f12a5ef527c5d8bea77",
    ("B", "sweep", "all", "column", "model"):
        "825b45f974654f6e4bfad7a37945776f1c467a431d4793989a593fa1be79c8d4",
    ("B", "sweep", "all", "column", "restructuring"):
        "d85b449de35231327304da06bf1807d63f434e475eebc204d3aad56070849d9e",
    ("B", "sweep-down", "all", "floor", "model"):
        "7c91cc83dd7b25c532647ad2c86eb2dc7b0950c25c0e10210d86c5491ed30fff",
    ("B", "sweep-down", "all", "floor", "restructuring"):
        "90522a9420445485ba16628de41fa206adbdc9b69bf1c1a40a452a4515a53e98",
    ("B", "sweep-down", "all", "column", "model"):
        "1ab8a4ae139836bc349d7f02aae1ef985cb9b39e8a4adca782f41e99c10b0a7d",
    ("B", "sweep-down", "all", "column", "restructuring"):
        "5ec703755eb55df4d2eda70d7d566d1fdb11b167cc23cf04a4eab87d76e01c1e",
    ("B", "parallel", "all", "floor", "model"):
        "d6ec20573865603b49a6c4ffc5d35851464369bd6ff2b79cc137b28d862e3dd7",
    ("B", "parallel", "all", "floor", "restructuring"):
        "afcb13a02dceaee5fb05040deb4c6bfd2ea4d7f347939f903b4492f0c6c868bb",
    ("B", "parallel", "all", "column", "model"):
        "2cd78f81cffbb96214019264b6e364f1633bec2177b27678ddf5a908f833dfe8",
    ("B", "parallel", "all", "column", "restructuring"):
        "068bef1ba140ba264785e53b5f9de62120aa6403eaca985fadd97b5cfc799c31",
}


@pytest.mark.parametrize("engine", sorted(RUN_HASHES))
def test_a_2000_event_lattice_run_keeps_its_bytes(tmp_path, engine):
    out = run(engine=engine, width=30, grains=600, events=2000, seed=1,
              out=tmp_path / "run", progress=False)
    expected = dict(RUN_HASHES[engine])
    assert kernel_columns_digest(read_events(out / "avalanches.parquet")) == expected.pop("columns")
    for name, digest in expected.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name


def _event_digest(pile: LatticePile, events: int) -> str:
    digest = hashlib.sha256()
    for _ in range(events):
        event = pile.avalanche()
        digest.update(np.array([event.removed, event.size, event.grains, event.lifetime,
                                *event.removed_xy, *event.replaced_xy],
                               dtype=np.float64).tobytes())
        digest.update(np.asarray(event.moved, dtype=np.int64).tobytes())
    x, y = pile.sites()
    digest.update(x.tobytes())
    digest.update(y.tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize(("model", "order", "examine", "removal", "deposition"),
                         sorted(EVENT_HASHES))
def test_every_option_keeps_its_events(model, order, examine, removal, deposition):
    pile = LatticePile.deposit(grains=300, width=20, rng=7, model=model, update_order=order,
                               examine=examine, removal=removal, deposition=deposition)
    key = (model, order, examine, removal, deposition)
    assert _event_digest(pile, 300) == EVENT_HASHES[key]
