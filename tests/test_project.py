import ast
import re
from pathlib import Path

ROOT = Path(__file__).parent.parent


def test_ci_runs_exactly_the_readme_setup_commands() -> None:
    readme = (ROOT / "README.md").read_text()
    setup_section = readme.split("## Set-up", 1)[1]
    commands = re.search(r"```bash\n(.*?)```", setup_section, re.DOTALL)
    assert commands is not None
    readme_commands = commands.group(1).strip().splitlines()
    assert len(readme_commands) == 2
    ci_commands = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert ci_commands[-2:] == readme_commands


def test_version_matches_package_data() -> None:
    import sb3_rlad

    assert sb3_rlad.__version__ == (ROOT / "sb3_rlad" / "version.txt").read_text().strip()
    assert (ROOT / "sb3_rlad" / "py.typed").exists()


def package_imports() -> dict[str, set[str]]:
    """:return: For each module of sb3_rlad, the sb3_rlad modules it imports (at any place in the file)"""
    modules = {
        ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): path
        for path in (ROOT / "sb3_rlad").rglob("*.py")
    }
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        imported: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            targets = [alias.name for alias in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:
                targets = [node.module, *(f"{node.module}.{alias.name}" for alias in node.names)]
            imported |= {target for target in targets if target in modules}
        graph[name] = imported - {name}
    return graph


def test_the_package_has_no_import_circle() -> None:
    graph = package_imports()
    # Package __init__ files re-export their own modules: an edge into a package's own module is not a circle
    edges = {name: {target for target in targets if not target.startswith(f"{name}.")} for name, targets in graph.items()}
    visiting: list[str] = []
    done: set[str] = set()

    def visit(module: str) -> None:
        if module in visiting:
            raise AssertionError(f"import circle: {' -> '.join([*visiting[visiting.index(module) :], module])}")
        if module in done:
            return
        visiting.append(module)
        for target in edges[module]:
            visit(target)
        visiting.pop()
        done.add(module)

    for module in edges:
        visit(module)


def test_layers_import_only_downwards() -> None:
    """common < detectors < rlad < the algorithms < the command-line tools; the detectors never see the RLAD layer."""
    graph = package_imports()
    higher = {
        "sb3_rlad.common": ("sb3_rlad.detectors", "sb3_rlad.rlad", "sb3_rlad.rlad_", "sb3_rlad.zoo"),
        "sb3_rlad.detectors": ("sb3_rlad.rlad", "sb3_rlad.zoo", "sb3_rlad.sac", "sb3_rlad.td3"),
        "sb3_rlad.rlad.weights": ("sb3_rlad.detectors",),
    }
    for layer, forbidden in higher.items():
        for module, targets in graph.items():
            if module.startswith(layer):
                # The top-level package imports every algorithm: a lower layer never imports it either
                assert not [t for t in targets if t.startswith(forbidden) or t == "sb3_rlad"], f"{module} imports {targets}"


# The plain algorithms, and the offline loop and update pieces every algorithm shares
PLAIN_ALGORITHMS = ("sac", "td3", "tqc", "crossq", "cql", "iql", "bear", "bc", "td3_bc", "rebrac")
SHARED_PIECES = ("offline", "finetuning", "update_monitor", "update_terms", "soft_actor_critic")
PLAIN_CODE = [*(f"sb3_rlad/{name}" for name in PLAIN_ALGORITHMS), *(f"sb3_rlad/common/{name}.py" for name in SHARED_PIECES)]


def test_the_baselines_and_the_offline_loop_know_nothing_of_rlad() -> None:
    """No RLAD name (the layer, its detectors, its hooks) in their code; the package's own name aside."""
    rlad_name = re.compile(r"rlad|detector|bootstrap_terms|actor_objective|layer_statistics", re.IGNORECASE)
    paths = [path for name in PLAIN_CODE for path in sorted((ROOT / name).rglob("*.py")) or [ROOT / name]]
    assert len(paths) > len(PLAIN_CODE)
    for path in paths:
        for number, line in enumerate(path.read_text().splitlines(), 1):
            words = re.sub(r"sb3[_-]rlad", "", line)
            assert not rlad_name.search(words), f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
