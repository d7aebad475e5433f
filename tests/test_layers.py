"""The layers of mprrl/ (mprrl/__init__.py, README "The layers"): every module imports only its own layer or those
below it, read statically from the code with `ast` (imports inside functions count too), and no modules import
each other in a circle."""
import ast
from pathlib import Path

from conftest import ROOT

# Bottom to top. A domain's figures.py is report code (stage 03b and 05 read it); its development tools with a
# command line of their own sit with the tools.
LAYERS = ["infra", "learners", "domains", "methods", "report", "tools"]
DOMAIN_REPORT = {"figures"}
DOMAIN_TOOLS = {"health", "yaw_oracle", "evidence_check"}


def layer_of(module):
    """The layer of a module of mprrl (dotted name), or of a stage or bench script ("tools")."""
    parts = module.split(".")
    if parts[0] != "mprrl":
        return "tools"
    if len(parts) == 1:
        return "methods"  # the package's face: it pins the numerics and registers the domains' gymnasium ids
    top = parts[1]
    if top in ("methods", "config", "gates", "loading"):
        return "methods"
    if top == "domains" and len(parts) >= 4 and parts[3] in DOMAIN_REPORT:
        return "report"
    if top == "domains" and len(parts) >= 4 and parts[3] in DOMAIN_TOOLS:
        return "tools"
    return top


def module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def is_main_block(node):
    return (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")


def kit_imports(path, script=True):
    """The mprrl modules a file imports: `import a.b`, `from a import b` (b a module where it is one), anywhere;
    script=False leaves out its `if __name__ == "__main__":` block (the file run as a script, not the module)."""
    found = set()
    tree = ast.parse(path.read_text())
    if not script:
        tree.body = [node for node in tree.body if not is_main_block(node)]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mprrl"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mprrl":
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if module_path(sub) is not None else node.module)
    return found


def module_path(module):
    base = ROOT.joinpath(*module.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def sources():
    kit = sorted((ROOT / "mprrl").rglob("*.py"))
    scripts = sorted(ROOT.glob("0*.py")) + sorted((ROOT / "bench").glob("*.py"))
    return kit + scripts


def test_every_import_runs_down_the_layers():
    upward = []
    for path in sources():
        mine = LAYERS.index(layer_of(module_name(path)))
        for module in sorted(kit_imports(path)):
            theirs = LAYERS.index(layer_of(module))
            if theirs > mine:
                upward.append(f"{path.relative_to(ROOT)} ({LAYERS[mine]}) imports {module} ({LAYERS[theirs]})")
    assert not upward, "imports that run up the layers:\n" + "\n".join(upward)


def test_no_modules_import_each_other_in_a_circle():
    graph = {module_name(p): {m for m in kit_imports(p, script=False) if module_path(m)} for p in sources()}
    graph = {m: {d for d in deps if d != m and not m.startswith(d + ".")} for m, deps in graph.items()}
    state, circles = {}, []

    def visit(node, trail):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                circles.append(trail[trail.index(nxt):] + [nxt] if nxt in trail else [node, nxt])
            elif nxt not in state:
                visit(nxt, trail + [nxt])
        state[node] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert not circles, "\n".join(" -> ".join(c) for c in circles)


def test_a_domain_imports_no_other_domain():
    crossing = []
    for path in sorted((ROOT / "mprrl" / "domains").glob("*/*.py")):
        own = path.parent.name
        for module in kit_imports(path):
            parts = module.split(".")
            if parts[:2] == ["mprrl", "domains"] and len(parts) > 2 and parts[2] != own:
                crossing.append(f"{path.relative_to(ROOT)} imports {module}")
    assert not crossing, crossing


def test_the_layer_table_names_every_package():
    packages = {p.name for p in (ROOT / "mprrl").iterdir() if (p / "__init__.py").is_file()}
    modules = {p.stem for p in (ROOT / "mprrl").glob("*.py") if p.stem != "__init__"}
    assert {layer_of(f"mprrl.{name}") for name in packages | modules} <= set(LAYERS)
    assert packages <= set(LAYERS) and modules <= {"methods", "config", "gates", "loading"}
