"""A small Hugging Face-compatible hub on 127.0.0.1, for tests of pushing and loading through
huggingface_hub's real client (point HF_ENDPOINT at ``LocalHub.url``).

No writable hub server is on PyPI, so this one implements only what huggingface_hub 1.x calls when
LeRobot and lerobot_muvla push and load datasets and checkpoints: repo create, README YAML
validation, preupload (regular / LFS mode), the LFS batch API with single-part PUT upload and
verify, ndjson commits, branches, tags, refs, repo info, tree listing, paths-info, the (empty)
agent-harness registry huggingface_hub reads for its user agent, and resolve (HEAD / GET with
ETag, X-Repo-Commit, Content-Length, Range; LFS files answer with a same-host 302 carrying
X-Linked-Etag / X-Linked-Size, as the real hub redirects them to its CDN).

Commit, tree and blob ids are real git object ids (sha1 of the git objects, LFS files as pointer
files), file contents are stored content-addressed (sha256) under the storage folder. Not
implemented: Xet storage (clients must set HF_HUB_DISABLE_XET=1), authentication and permissions
(any token or none is accepted; ``private`` is only recorded), pull requests, multipart LFS,
deletions of repos, pagination, spaces and buckets. Any other route answers 501 naming itself.

``LocalHub.fail(route, status, message)`` makes the next request(s) to a route fail, and
``LocalHub.requests`` records (method, route, path) of every request, for tests.

Run it by hand: ``python tests/hub_server.py --root /tmp/hub --port 8765`` then
``HF_ENDPOINT=http://127.0.0.1:8765 HF_HUB_DISABLE_XET=1 ...``.
"""

from __future__ import annotations

import base64
import fnmatch
import hashlib
import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, quote, unquote, urlsplit

REPO_TYPES = {"models": "model", "datasets": "dataset"}
URL_PREFIX = {"model": "", "dataset": "datasets/"}
DEFAULT_USER = "local-user"
LFS_PATTERNS = ("*.safetensors", "*.parquet", "*.bin", "*.pt", "*.pth", "*.mp4", "*.png", "*.jpg", "*.npz")
GITATTRIBUTES = "".join(f"{p} filter=lfs diff=lfs merge=lfs -text\n" for p in LFS_PATTERNS).encode()
LFS_MIN_SIZE = 5 * 1024 * 1024  # regular files are <= 5 MB on the real hub


class HubError(Exception):
    """An HTTP error answer: status, message, and the X-Error-Code huggingface_hub maps to exceptions."""

    def __init__(self, status: int, message: str, code: str | None = None, headers: dict | None = None):
        super().__init__(message)
        self.status, self.message, self.code, self.headers = status, message, code, headers or {}


# --------------------------------------------------------------------------- git object ids
def _git_id(kind: str, body: bytes) -> str:
    return hashlib.sha1(f"{kind} {len(body)}\0".encode() + body).hexdigest()


def lfs_pointer(sha256: str, size: int) -> bytes:
    return f"version https://git-lfs.github.com/spec/v1\noid sha256:{sha256}\nsize {size}\n".encode()


@dataclass
class Entry:
    """One file of a commit's tree: content sha256, size, whether it is stored as an LFS pointer."""

    sha256: str
    size: int
    lfs: bool
    blob_id: str  # git id of the content, or of the LFS pointer file

    def to_json(self) -> dict:
        return {"sha256": self.sha256, "size": self.size, "lfs": self.lfs, "blob_id": self.blob_id}


def _tree_ids(files: dict[str, Entry]) -> dict[str, str]:
    """Git tree ids of every folder ('' is the root), built bottom-up like `git write-tree`."""
    children: dict[str, dict[str, tuple[str, str]]] = {"": {}}
    for path in files:
        parts = path.split("/")
        for i in range(1, len(parts)):
            children.setdefault("/".join(parts[:i]), {})
    for path, entry in files.items():
        parent, _, name = path.rpartition("/")
        children[parent][name] = ("100644", entry.blob_id)
    ids: dict[str, str] = {}
    for folder in sorted(children, key=lambda f: -f.count("/") - (f != "")):
        items = children[folder]
        for sub in [f for f in children if f and f.rpartition("/")[0] == folder]:
            items[sub.rpartition("/")[2]] = ("40000", ids[sub])
        # git sorts entries by name, folders as if their name ended with "/"
        order = sorted(items, key=lambda n: n + "/" if items[n][0] == "40000" else n)
        body = b"".join(f"{items[n][0]} {n}".encode() + b"\0" + bytes.fromhex(items[n][1]) for n in order)
        ids[folder] = _git_id("tree", body)
    return ids


@dataclass
class Commit:
    oid: str
    parent: str | None
    message: str
    date: float
    files: dict[str, Entry]
    trees: dict[str, str]


@dataclass
class Repo:
    repo_type: str
    repo_id: str
    private: bool
    commits: dict[str, Commit] = field(default_factory=dict)
    branches: dict[str, str] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)
    lfs: set[str] = field(
        default_factory=set
    )  # LFS objects uploaded to THIS repo (the batch API is per repo)

    def resolve(self, revision: str) -> Commit:
        oid = self.branches.get(revision) or self.tags.get(revision)
        if oid is None and len(revision) >= 7:
            matches = [c for c in self.commits if c.startswith(revision)]
            oid = matches[0] if len(matches) == 1 else None
        if oid is None:
            raise HubError(404, f"Invalid rev id: {revision}", "RevisionNotFound")
        return self.commits[oid]

    def commit(self, branch: str, files: dict[str, Entry], message: str) -> Commit:
        parent = self.branches.get(branch)
        trees = _tree_ids(files)
        date = time.time()
        stamp = f"{DEFAULT_USER} <{DEFAULT_USER}@127.0.0.1> {int(date)} +0000"
        body = f"tree {trees['']}\n" + (f"parent {parent}\n" if parent else "")
        body += f"author {stamp}\ncommitter {stamp}\n\n{message}\n"
        c = Commit(_git_id("commit", body.encode()), parent, message, date, files, trees)
        self.commits[c.oid] = c
        self.branches[branch] = c.oid
        return c


# --------------------------------------------------------------------------- storage
class HubStore:
    """Repos (in memory, dumped to ROOT/repos/*.json after each change) and blobs (ROOT/objects)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        (self.root / "objects").mkdir(parents=True, exist_ok=True)
        (self.root / "repos").mkdir(parents=True, exist_ok=True)
        self.repos: dict[tuple[str, str], Repo] = {}
        self.lock = threading.RLock()

    def blob_path(self, sha256: str) -> Path:
        return self.root / "objects" / sha256

    def put_blob(self, data: bytes) -> str:
        sha = hashlib.sha256(data).hexdigest()
        path = self.blob_path(sha)
        if not path.exists():
            tmp = path.with_suffix(f".{threading.get_ident()}.tmp")
            tmp.write_bytes(data)
            tmp.replace(path)
        return sha

    def entry(self, data: bytes, lfs: bool) -> Entry:
        sha = self.put_blob(data)
        blob = lfs_pointer(sha, len(data)) if lfs else data
        return Entry(sha, len(data), lfs, _git_id("blob", blob))

    def repo(self, repo_type: str, repo_id: str) -> Repo:
        repo = self.repos.get((repo_type, repo_id))
        if repo is None:
            raise HubError(404, f"Repository not found: {repo_type} {repo_id}", "RepoNotFound")
        return repo

    def create(self, repo_type: str, repo_id: str, private: bool) -> Repo:
        repo = Repo(repo_type, repo_id, private)
        repo.commit("main", {".gitattributes": self.entry(GITATTRIBUTES, lfs=False)}, "initial commit")
        self.repos[(repo_type, repo_id)] = repo
        self.save(repo)
        return repo

    def save(self, repo: Repo) -> None:
        state = {
            "type": repo.repo_type,
            "id": repo.repo_id,
            "private": repo.private,
            "branches": repo.branches,
            "tags": repo.tags,
            "lfs": sorted(repo.lfs),
            "commits": {
                c.oid: {
                    "parent": c.parent,
                    "message": c.message,
                    "date": c.date,
                    "files": {p: e.to_json() for p, e in c.files.items()},
                }
                for c in repo.commits.values()
            },
        }
        name = f"{repo.repo_type}--{repo.repo_id.replace('/', '--')}.json"
        tmp = self.root / "repos" / f".{name}.tmp"
        tmp.write_text(json.dumps(state, indent=1))
        tmp.replace(self.root / "repos" / name)


# --------------------------------------------------------------------------- HTTP
def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S.000Z", time.gmtime(t))


def _is_lfs(path: str, size: int, sample: bytes) -> bool:
    name = path.rsplit("/", 1)[-1]
    return size > LFS_MIN_SIZE or any(fnmatch.fnmatch(name, p) for p in LFS_PATTERNS) or b"\0" in sample


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    server: _Server

    def log_message(self, format, *args):  # noqa: A002 - quiet: tests read LocalHub.requests instead
        pass

    # ---------------------------------------------------------------- plumbing
    def _body(self) -> bytes:
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            out = b""
            while True:
                size = int(self.rfile.readline().split(b";")[0].strip() or b"0", 16)
                if size == 0:
                    self.rfile.readline()
                    return out
                out += self.rfile.read(size)
                self.rfile.readline()
        n = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(n) if n else b""

    def _send(self, status: int, body: bytes = b"", headers: dict | None = None, ctype="application/json"):
        self.send_response(status)
        headers = {"Content-Type": ctype, **(headers or {})}
        headers.setdefault("Content-Length", str(len(body)))
        for k, v in headers.items():
            self.send_header(k, str(v))
        self.end_headers()
        if self.command != "HEAD" and body:
            self.wfile.write(body)

    def _json(self, obj, status: int = 200, headers: dict | None = None):
        self._send(status, json.dumps(obj).encode(), headers)

    def _error(self, e: HubError):
        headers = {"X-Error-Message": e.message, **e.headers}
        if e.code:
            headers["X-Error-Code"] = e.code
        self._json({"error": e.message}, e.status, headers)

    def _dispatch(self):
        url = urlsplit(self.path)
        self.query = parse_qs(url.query)
        parts = [unquote(p) for p in url.path.strip("/").split("/")]
        self.body = self._body()
        hub: LocalHub = self.server.hub
        try:
            route, handler, args = self._route(parts)
        except HubError as e:  # recorded as "unknown": tests assert the flows need no other route
            hub.requests.append((self.command, "unknown", url.path))
            self._error(e)
            return
        hub.requests.append((self.command, route, url.path))
        try:
            hub.maybe_fail(route)
            with hub.store.lock:
                handler(*args)
        except HubError as e:
            self._error(e)
        except (KeyError, ValueError, TypeError) as e:  # a request this hub cannot read: say so, no 500
            self._error(HubError(400, f"malformed {route} request: {type(e).__name__}: {e}"))

    do_GET = do_POST = do_PUT = do_DELETE = do_HEAD = _dispatch

    def _route(self, p: list[str]):
        m = self.command
        if p[:2] == ["api", "repos"] and p[2:] == ["create"] and m == "POST":
            return "create", self.create_repo, ()
        if p == ["api", "validate-yaml"] and m == "POST":
            return "validate-yaml", self.validate_yaml, ()
        if p == ["api", "agent-harnesses"] and m == "GET":  # huggingface_hub's user-agent registry
            return "agent-harnesses", lambda: self._json({"standardEnvVars": [], "harnesses": {}}), ()
        if p[:1] == ["lfs-objects"] and len(p) == 5 and p[1] in URL_PREFIX and m == "PUT":
            return "lfs-upload", self.lfs_put, (p[1], f"{p[2]}/{p[3]}", p[4])
        if p[:1] == ["lfs-verify"] and len(p) == 5 and p[1] in URL_PREFIX and m == "POST":
            return "lfs-verify", self.lfs_verify, (p[1], f"{p[2]}/{p[3]}", p[4])
        if len(p) >= 4 and p[0] == "api" and p[1] in REPO_TYPES:
            repo_type, repo_id, rest = REPO_TYPES[p[1]], f"{p[2]}/{p[3]}", p[4:]
            api = {
                ("GET", ""): ("info", self.info),
                ("GET", "revision"): ("info", self.info),
                ("GET", "refs"): ("refs", self.refs),
                ("GET", "tree"): ("tree", self.tree),
                ("POST", "paths-info"): ("paths-info", self.paths_info),
                ("POST", "preupload"): ("preupload", self.preupload),
                ("POST", "commit"): ("commit", self.commit),
                ("POST", "tag"): ("tag", self.create_tag),
                ("DELETE", "tag"): ("delete-tag", self.delete_tag),
                ("POST", "branch"): ("branch", self.create_branch),
                ("DELETE", "branch"): ("delete-branch", self.delete_branch),
            }.get((m, rest[0] if rest else ""))
            if api:
                return api[0], api[1], (repo_type, repo_id, rest[1:])
        repo_type, q = ("dataset", p[1:]) if p[:1] == ["datasets"] else ("model", p)
        if len(q) >= 5 and q[2] == "resolve" and m in ("GET", "HEAD"):
            return "resolve", self.resolve, (repo_type, f"{q[0]}/{q[1]}", q[3], "/".join(q[4:]))
        if len(q) == 6 and q[1].endswith(".git") and q[2:] == ["info", "lfs", "objects", "batch"]:
            return "lfs-batch", self.lfs_batch, (repo_type, f"{q[0]}/{q[1][:-4]}")
        if p[:1] == ["lfs-files"] and len(p) == 2 and m in ("GET", "HEAD"):
            return "lfs-file", self.lfs_file, (p[1],)
        raise HubError(501, f"not implemented by the local test hub: {m} /{'/'.join(p)}")

    def _url(self, path: str) -> str:
        return f"{self.server.hub.url}/{path}"

    def _payload(self) -> dict:
        try:
            return json.loads(self.body or b"{}")
        except json.JSONDecodeError as e:
            raise HubError(400, f"request body is not JSON: {e}") from None

    # ---------------------------------------------------------------- repos
    def create_repo(self):
        d = self._payload()
        repo_type = d.get("type") or "model"
        if repo_type not in URL_PREFIX:
            raise HubError(400, f"repo type {repo_type!r} is not supported by the local test hub")
        repo_id = f"{d.get('organization') or DEFAULT_USER}/{d['name']}"
        url = self._url(f"{URL_PREFIX[repo_type]}{repo_id}")
        store = self.server.hub.store
        if (repo_type, repo_id) in store.repos:  # the client reads the url from the 409 too
            self._json({"error": f"You already created this {repo_type} repo", "url": url}, 409)
            return
        private = d.get("visibility") == "private" or bool(d.get("private"))  # 1.x sends visibility
        store.create(repo_type, repo_id, private)
        self._json({"url": url, "name": repo_id, "id": repo_id})

    def validate_yaml(self):
        import yaml

        content = self._payload().get("content", "")
        errors = []
        if content.startswith("---"):
            head = content.split("\n---", 1)[0][3:]
            try:
                meta = yaml.safe_load(head)
                if meta is not None and not isinstance(meta, dict):
                    errors.append({"message": "metadata must be a YAML mapping"})
            except yaml.YAMLError as e:
                errors.append({"message": f"invalid YAML: {e}"})
        if errors:
            self._json({"errors": errors, "warnings": []}, 400)
        else:
            self._json({"errors": [], "warnings": []})

    def _repo(self, repo_type: str, repo_id: str) -> Repo:
        return self.server.hub.store.repo(repo_type, repo_id)

    def info(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        c = repo.resolve("/".join(rest) if rest else "main")
        self._json(
            {
                "id": repo_id,
                "author": repo_id.split("/")[0],
                "sha": c.oid,
                "private": repo.private,
                "lastModified": _iso(c.date),
                "tags": [],
                "siblings": [{"rfilename": p} for p in sorted(c.files)],
                "usedStorage": sum(e.size for e in c.files.values()),
            }
        )

    def refs(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)

        def refs(names: dict, kind: str) -> list:
            return [
                {"name": n, "ref": f"refs/{kind}/{n}", "targetCommit": o} for n, o in sorted(names.items())
            ]

        self._json(
            {"branches": refs(repo.branches, "heads"), "tags": refs(repo.tags, "tags"), "converts": []}
        )

    # ---------------------------------------------------------------- listing
    def _file_json(self, path: str, e: Entry) -> dict:
        out = {"type": "file", "oid": e.blob_id, "size": e.size, "path": path}
        if e.lfs:
            out["lfs"] = {"oid": e.sha256, "size": e.size, "pointerSize": len(lfs_pointer(e.sha256, e.size))}
        return out

    def _listing(self, c: Commit, folder: str, recursive: bool) -> list[dict]:
        prefix = f"{folder}/" if folder else ""
        if folder and folder not in c.trees:
            raise HubError(404, f"folder {folder!r} not found", "EntryNotFound")
        out = []
        for sub, oid in sorted(c.trees.items()):
            if sub.startswith(prefix) and sub != folder and (recursive or "/" not in sub[len(prefix) :]):
                out.append({"type": "directory", "oid": oid, "size": 0, "path": sub})
        for path, e in sorted(c.files.items()):
            if path.startswith(prefix) and (recursive or "/" not in path[len(prefix) :]):
                out.append(self._file_json(path, e))
        return out

    def tree(self, repo_type, repo_id, rest):
        c = self._repo(repo_type, repo_id).resolve(rest[0] if rest else "main")
        recursive = self.query.get("recursive", ["false"])[0].lower() in ("1", "true")
        self._json(self._listing(c, "/".join(rest[1:]), recursive))

    def paths_info(self, repo_type, repo_id, rest):
        c = self._repo(repo_type, repo_id).resolve(rest[0] if rest else "main")
        form = parse_qs(self.body.decode())
        out = []
        for path in form.get("paths", []):
            path = path.strip("/")
            if path in c.files:
                out.append(self._file_json(path, c.files[path]))
            elif path in c.trees:
                out.append({"type": "directory", "oid": c.trees[path], "path": path})
        self._json(out)

    # ---------------------------------------------------------------- upload
    def _branch(self, repo: Repo, revision: str) -> str:
        if "create_pr" in self.query:
            raise HubError(400, "pull requests are not implemented by the local test hub")
        if revision not in repo.branches:
            raise HubError(404, f"Invalid rev id: {revision} is not a branch", "RevisionNotFound")
        return revision

    def preupload(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        head = repo.commits[repo.branches[self._branch(repo, rest[0] if rest else "main")]]
        files = []
        for f in self._payload().get("files", []):
            lfs = _is_lfs(f["path"], int(f["size"]), base64.b64decode(f.get("sample", "")))
            old = head.files.get(f["path"])
            oid = None
            if old is not None:  # the client skips files whose oid did not change
                oid = old.sha256 if old.lfs else old.blob_id
            files.append(
                {
                    "path": f["path"],
                    "uploadMode": "lfs" if lfs else "regular",
                    "shouldIgnore": False,
                    "oid": oid,
                }
            )
        self._json({"files": files, "commitOid": head.oid})

    def lfs_batch(self, repo_type, repo_id):
        repo = self._repo(repo_type, repo_id)
        d = self._payload()
        if d.get("operation") != "upload":
            raise HubError(400, "only LFS uploads are implemented by the local test hub")
        objects = []
        for o in d.get("objects", []):
            obj = {"oid": o["oid"], "size": int(o["size"]), "authenticated": True}
            if o["oid"] not in repo.lfs:  # no actions: the client skips the upload
                where = f"{repo_type}/{repo_id}/{o['oid']}"
                obj["actions"] = {
                    "upload": {"href": self._url(f"lfs-objects/{where}"), "header": {}},
                    "verify": {"href": self._url(f"lfs-verify/{where}"), "header": {}},
                }
            objects.append(obj)
        self._json(
            {"transfer": "basic", "objects": objects},
            headers={"Content-Type": "application/vnd.git-lfs+json"},
        )

    def lfs_put(self, repo_type, repo_id, oid):
        repo = self._repo(repo_type, repo_id)
        if hashlib.sha256(self.body).hexdigest() != oid:
            raise HubError(400, f"uploaded content does not match LFS oid {oid}")
        self.server.hub.store.put_blob(self.body)
        repo.lfs.add(oid)
        self.server.hub.store.save(repo)
        self._send(200)

    def lfs_verify(self, repo_type, repo_id, oid):
        repo = self._repo(repo_type, repo_id)
        d = self._payload()
        path = self.server.hub.store.blob_path(oid)
        if oid not in repo.lfs or path.stat().st_size != int(d.get("size", -1)):
            raise HubError(422, f"LFS object {oid} is missing or has the wrong size")
        self._json({"success": True})

    def commit(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        branch = self._branch(repo, rest[0] if rest else "main")
        store = self.server.hub.store
        lines = [json.loads(line) for line in self.body.splitlines() if line.strip()]
        if not lines or lines[0].get("key") != "header":
            raise HubError(400, "commit payload must start with a header line")
        header = lines[0]["value"]
        head = repo.commits[repo.branches[branch]]
        parent = header.get("parentCommit")
        if parent and not head.oid.startswith(parent):
            raise HubError(412, f"parent commit {parent} is not the head of {branch} ({head.oid})")
        files = dict(head.files)
        for line in lines[1:]:
            key, v = line["key"], line["value"]
            path = v.get("path", "").strip("/")
            if key == "file":
                if v.get("encoding", "base64") != "base64":
                    raise HubError(400, f"unsupported encoding {v.get('encoding')!r} for {path}")
                data = base64.b64decode(v["content"])
                files[path] = store.entry(data, lfs=False)
            elif key == "lfsFile":
                blob = store.blob_path(v["oid"])
                if v["oid"] not in repo.lfs:
                    raise HubError(422, f"LFS object {v['oid']} of {path} was never uploaded to {repo_id}")
                size = blob.stat().st_size
                files[path] = Entry(v["oid"], size, True, _git_id("blob", lfs_pointer(v["oid"], size)))
            elif key == "deletedFile":
                if files.pop(path, None) is None:
                    raise HubError(404, f"A file with this name doesn't exist: {path}", "EntryNotFound")
            elif key == "deletedFolder":
                for p in [p for p in files if p.startswith(path + "/")]:
                    del files[p]
            else:
                raise HubError(400, f"commit operation {key!r} is not implemented by the local test hub")
        c = repo.commit(branch, files, header.get("summary") or "commit")
        store.save(repo)
        prefix = URL_PREFIX[repo_type]
        self._json(
            {"commitUrl": self._url(f"{prefix}{repo_id}/commit/{c.oid}"), "commitOid": c.oid, "success": True}
        )

    # ---------------------------------------------------------------- refs
    def create_tag(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        c = repo.resolve(rest[0] if rest else "main")
        tag = self._payload().get("tag")
        if not tag:
            raise HubError(400, "missing tag name")
        if tag in repo.tags:
            raise HubError(409, f"Tag {tag} already exists")
        repo.tags[tag] = c.oid
        self.server.hub.store.save(repo)
        self._json({"success": True})

    def delete_tag(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        if not rest or rest[0] not in repo.tags:
            raise HubError(404, f"Invalid rev id: tag {'/'.join(rest)} not found", "RevisionNotFound")
        del repo.tags[rest[0]]
        self.server.hub.store.save(repo)
        self._json({"success": True})

    def create_branch(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        branch = "/".join(rest)
        if branch in repo.branches:
            raise HubError(409, f"Branch {branch} already exists")
        repo.branches[branch] = repo.resolve(self._payload().get("startingPoint") or "main").oid
        self.server.hub.store.save(repo)
        self._json({"success": True})

    def delete_branch(self, repo_type, repo_id, rest):
        repo = self._repo(repo_type, repo_id)
        branch = "/".join(rest)
        if branch not in repo.branches or branch == "main":
            raise HubError(404, f"Invalid rev id: branch {branch} cannot be deleted", "RevisionNotFound")
        del repo.branches[branch]
        self.server.hub.store.save(repo)
        self._json({"success": True})

    # ---------------------------------------------------------------- download
    def resolve(self, repo_type, repo_id, revision, path):
        c = self._repo(repo_type, repo_id).resolve(revision)
        headers = {"X-Repo-Commit": c.oid}
        e = c.files.get(path)
        if e is None:
            raise HubError(404, f"Entry not found: {path}", "EntryNotFound", headers=headers)
        if e.lfs:  # the real hub redirects LFS files to its CDN; the metadata rides on the 302
            target = f"/lfs-files/{e.sha256}?commit={c.oid}&name={quote(path.rsplit('/', 1)[-1])}"
            headers.update({"Location": target, "X-Linked-Etag": f'"{e.sha256}"', "X-Linked-Size": e.size})
            self._send(302, b"", {**headers, "ETag": f'"{e.blob_id}"'})
            return
        self._file(e, {**headers, "ETag": f'"{e.blob_id}"'})

    def lfs_file(self, sha256):
        path = self.server.hub.store.blob_path(sha256)
        if not path.exists():
            raise HubError(404, f"LFS object {sha256} not found", "EntryNotFound")
        commit = self.query.get("commit", [""])[0]
        e = Entry(sha256, path.stat().st_size, True, "")
        self._file(e, {"X-Repo-Commit": commit, "ETag": f'"{sha256}"'})

    def _file(self, e: Entry, headers: dict):
        data = self.server.hub.store.blob_path(e.sha256).read_bytes()
        headers["Accept-Ranges"] = "bytes"
        rng = self.headers.get("Range")
        if rng and rng.startswith("bytes="):
            start_s, _, end_s = rng[6:].partition("-")
            start, end = int(start_s or 0), int(end_s) if end_s else len(data) - 1
            if start >= len(data):
                raise HubError(
                    416,
                    f"range {rng} outside {len(data)} bytes",
                    headers={"Content-Range": f"bytes */{len(data)}"},
                )
            headers["Content-Range"] = f"bytes {start}-{end}/{len(data)}"
            self._send(206, data[start : end + 1], headers, ctype="application/octet-stream")
            return
        self._send(200, data, headers, ctype="application/octet-stream")


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    hub: LocalHub


@dataclass
class _Failure:
    status: int
    message: str
    times: int


class LocalHub:
    """The hub on 127.0.0.1:<free port>, storing under ``root``; a context manager."""

    def __init__(self, root: str | Path, port: int = 0):
        self.store = HubStore(Path(root))
        self.requests: list[tuple[str, str, str]] = []
        self._failures: dict[str, _Failure] = {}
        self._server = _Server(("127.0.0.1", port), Handler)
        self._server.hub = self
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}"
        self._thread = threading.Thread(
            target=self._server.serve_forever, args=(0.05,), name="local-hub", daemon=True
        )

    def fail(self, route: str, status: int = 507, message: str = "injected failure", times: int = 1) -> None:
        """The next ``times`` requests to ``route`` (e.g. "lfs-upload", "commit") answer ``status``."""
        self._failures[route] = _Failure(status, message, times)

    def maybe_fail(self, route: str) -> None:
        f = self._failures.get(route)
        if f is not None and f.times > 0:
            f.times -= 1
            raise HubError(f.status, f.message)

    def repo(self, repo_type: str, repo_id: str) -> Repo:
        return self.store.repo(repo_type, repo_id)

    def point_client(self, monkeypatch, cache_dir: str | Path) -> None:
        """Point huggingface_hub in THIS process at the hub, as HF_ENDPOINT / HF_HUB_DISABLE_XET would
        have at import (subprocesses get the env vars instead): every default endpoint, and the
        agent-harness registry huggingface_hub fetches for its user agent, resolve here."""
        from huggingface_hub import constants

        monkeypatch.setattr(constants, "ENDPOINT", self.url)
        template = self.url + "/{repo_id}/resolve/{revision}/{filename}"  # derived from ENDPOINT at import
        monkeypatch.setattr(constants, "HUGGINGFACE_CO_URL_TEMPLATE", template)
        monkeypatch.setattr(constants, "HF_HUB_DISABLE_XET", True)
        monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
        monkeypatch.setattr(constants, "AGENT_HARNESSES_PATH", str(Path(cache_dir) / "agent_harnesses.json"))
        monkeypatch.setenv("HF_TOKEN", "hf_local_test_token")

    def start(self) -> LocalHub:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def __enter__(self) -> LocalHub:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def main() -> None:
    import argparse

    p = argparse.ArgumentParser(description="Serve a local test hub on 127.0.0.1 (see the module docstring).")
    p.add_argument("--root", required=True, help="storage folder")
    p.add_argument("--port", type=int, default=8765)
    args = p.parse_args()
    hub = LocalHub(args.root, args.port)
    print(f"local hub at {hub.url} (HF_ENDPOINT={hub.url} HF_HUB_DISABLE_XET=1)", flush=True)
    hub._server.serve_forever()


if __name__ == "__main__":
    main()
