// folifarm plan viewer: draws the data in <script id="plan-data"> with three.js (global THREE,
// bundled into the page). World frame: the robot's base, z up, metres.
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("plan-data").textContent);
  const params = new URLSearchParams(location.search);
  const still = params.has("still");

  function f32(b64) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u.buffer;
  }
  const times = new Float32Array(f32(D.times));
  const robotPoses = new Float32Array(f32(D.robot_poses));
  const cupPoses = new Float32Array(f32(D.cup.poses));

  // -- task list ---------------------------------------------------------------------------
  document.getElementById("title").textContent = D.title;
  const list = document.getElementById("tasks");
  const items = D.tasks.map((t, i) => {
    const li = document.createElement("li");
    li.className = "task " + t.kind;
    li.innerHTML = `<span class="kind">${t.kind}</span> <b>${t.foliation}</b>
      <span class="cp">${t.coparam}</span> <span class="tt">${t.start.toFixed(2)}–${t.end.toFixed(2)} s</span>`;
    li.title = t.manifold;
    li.addEventListener("click", () => { setTime(t.start + 1e-3); });
    list.appendChild(li);
    return li;
  });

  // -- three.js scene ----------------------------------------------------------------------
  const view = document.getElementById("view");
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    view.textContent = "WebGL is not available in this browser: " + e;
    document.body.dataset.ready = "no-webgl";
    return;
  }
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  view.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f5f7);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 50);
  camera.up.set(0, 0, 1);
  camera.position.set(-0.45, -1.55, 1.05);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.set(0.5, 0.0, 0.22);
  controls.update();
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(1.5, -1.0, 3.0);
  scene.add(sun);
  const grid = new THREE.GridHelper(3, 30, 0xbbbbbb, 0xdddddd);
  grid.rotation.x = Math.PI / 2;
  grid.position.z = -0.051;
  scene.add(grid);

  function setPose(obj, a, k) {
    obj.position.set(a[k], a[k + 1], a[k + 2]);
    obj.quaternion.set(a[k + 3], a[k + 4], a[k + 5], a[k + 6]);
  }
  function meshGeometry(m) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(f32(m.positions)), 3));
    const ib = f32(m.indices);
    g.setIndex(new THREE.BufferAttribute(m.index_bytes === 2 ? new Uint16Array(ib) : new Uint32Array(ib), 1));
    g.computeVertexNormals();
    return g;
  }
  // Obstacles half transparent, so the robot and the cup stay visible inside shelves.
  const obstacleMat = new THREE.MeshStandardMaterial({ color: 0x9aa5b1, roughness: 0.8,
    transparent: true, opacity: 0.45, depthWrite: false });
  for (const ob of D.obstacles) {
    let g;
    if (ob.kind === "box") g = new THREE.BoxGeometry(ob.size[0], ob.size[1], ob.size[2]);
    else if (ob.kind === "cylinder") { g = new THREE.CylinderGeometry(ob.radius, ob.radius, ob.length, 48); g.rotateX(Math.PI / 2); }
    else if (ob.kind === "sphere") g = new THREE.SphereGeometry(ob.radius, 32, 16);
    else g = meshGeometry(ob);
    const mesh = new THREE.Mesh(g, obstacleMat);
    setPose(mesh, ob.pose, 0);
    scene.add(mesh);
    const edges = new THREE.LineSegments(new THREE.EdgesGeometry(g, 30), new THREE.LineBasicMaterial({ color: 0x5d6875 }));
    setPose(edges, ob.pose, 0);
    scene.add(edges);
  }
  const links = D.meshes.map((m) => {
    const c = m.color;
    const mesh = new THREE.Mesh(meshGeometry(m), new THREE.MeshStandardMaterial({
      color: new THREE.Color(c[0], c[1], c[2]), roughness: 0.45, metalness: 0.1 }));
    scene.add(mesh);
    return mesh;
  });
  // The object's collision shape (a box: full extents; a mesh: its convex hull; a cylinder:
  // axis along z), centred at half its height, then moved so its base is at z = 0.
  let cupGeo;
  if (D.cup.kind === "box") cupGeo = new THREE.BoxGeometry(D.cup.size[0], D.cup.size[1], D.cup.size[2]);
  else if (D.cup.kind === "mesh") cupGeo = meshGeometry(D.cup);
  else { cupGeo = new THREE.CylinderGeometry(D.cup.radius, D.cup.radius, D.cup.height, 48); cupGeo.rotateX(Math.PI / 2); }
  cupGeo.translate(0, 0, D.cup.height / 2);
  const cup = new THREE.Mesh(cupGeo, new THREE.MeshStandardMaterial({ color: 0xd9552b, roughness: 0.5 }));
  scene.add(cup);
  // Where the cup ends (the last placement), as a ghost, and the path of its base centre.
  const ghost = new THREE.Mesh(cupGeo, new THREE.MeshStandardMaterial({ color: 0x2e9e5b,
    transparent: true, opacity: 0.3, depthWrite: false }));
  setPose(ghost, D.cup.goal, 0);
  scene.add(ghost);
  const trail = new Float32Array(D.n_frames * 3);
  for (let k = 0; k < D.n_frames; k++) {
    for (let a = 0; a < 3; a++) trail[3 * k + a] = cupPoses[7 * k + a];
    trail[3 * k + 2] += D.cup.height / 2;
  }
  const trailGeo = new THREE.BufferGeometry();
  trailGeo.setAttribute("position", new THREE.BufferAttribute(trail, 3));
  scene.add(new THREE.Line(trailGeo, new THREE.LineBasicMaterial({ color: 0xd9552b })));

  // -- timeline ----------------------------------------------------------------------------
  const slider = document.getElementById("slider");
  const label = document.getElementById("time");
  const play = document.getElementById("play");
  slider.max = String(D.duration);
  let t = 0, playing = !still, last = null, current = -1;

  function frameAt(time) {
    let lo = 0, hi = times.length - 1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (times[mid] <= time) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function setTime(time) {
    t = Math.max(0, Math.min(D.duration, time));
    const k = frameAt(t), n = links.length;
    for (let j = 0; j < n; j++) setPose(links[j], robotPoses, (k * n + j) * 7);
    setPose(cup, cupPoses, k * 7);
    slider.value = String(t);
    label.textContent = `${t.toFixed(2)} / ${D.duration.toFixed(2)} s`;
    let task = D.tasks.findIndex((x) => t < x.end);
    if (task < 0) task = D.tasks.length - 1;
    if (task !== current) {
      if (current >= 0) items[current].classList.remove("current");
      items[task].classList.add("current");
      current = task;
      if (!still) items[task].scrollIntoView({ block: "nearest" });
    }
  }
  play.addEventListener("click", () => { playing = !playing; play.textContent = playing ? "Pause" : "Play"; if (playing && t >= D.duration) setTime(0); });
  slider.addEventListener("input", () => { playing = false; play.textContent = "Play"; setTime(parseFloat(slider.value)); });
  play.textContent = playing ? "Pause" : "Play";

  function resize() {
    const w = view.clientWidth, h = view.clientHeight;
    renderer.setSize(w, h, false);
    renderer.domElement.style.width = w + "px";
    renderer.domElement.style.height = h + "px";
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
  window.addEventListener("resize", resize);
  resize();
  const start = params.has("t") ? parseFloat(params.get("t")) * D.duration : 0;
  setTime(start);

  function tick(now) {
    if (playing && last !== null) {
      const nt = t + (now - last) / 1000;
      if (nt >= D.duration) { setTime(D.duration); playing = false; play.textContent = "Play"; }
      else setTime(nt);
    }
    last = now;
    controls.update();
    renderer.render(scene, camera);
    document.body.dataset.ready = "1";
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
})();
