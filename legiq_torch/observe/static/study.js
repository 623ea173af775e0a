// The study page: replays each episode on the grid up to the pause, then asks the question.
// The participant's anonymous id lives in localStorage, so a reload resumes at the next question.
"use strict";
const KEY = "legiq-observe-participant";
const STEP_MS = Number(new URLSearchParams(location.search).get("step_ms") ?? 250);
const LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ";
const $ = (id) => document.getElementById(id);
let current = null;   // the question shown
let askedAt = 0;      // when it was shown (ms)
let replay = null;    // {stimulus, shown} what the grid has replayed

async function participant() {
  let id = localStorage.getItem(KEY);
  if (!id) {
    id = (await api("api/participants", {})).participant;
    localStorage.setItem(KEY, id);
  }
  return id;
}

function drawGrid(layout) {
  const grid = $("grid");
  grid.style.gridTemplateColumns = `repeat(${layout.size}, 1fr)`;
  grid.replaceChildren();
  for (let cell = 0; cell < layout.size * layout.size; cell++) {
    const div = document.createElement("div");
    div.className = "cell";
    div.dataset.cell = cell;
    if (layout.walls.includes(cell)) div.classList.add("wall");
    if (cell === layout.start) div.classList.add("start");
    const goal = layout.goals.indexOf(cell);
    if (goal >= 0) { div.classList.add("goal"); div.textContent = LETTERS[goal]; }
    grid.appendChild(div);
  }
}

function showRobot(cells, upTo) {
  for (const div of $("grid").children) div.classList.remove("robot", "trail");
  for (let k = 0; k < upTo; k++) $("grid").children[cells[k]].classList.add("trail");
  $("grid").children[cells[upTo]].classList.add("robot");
  $("grid").dataset.step = upTo;
}

async function animate(q) {
  const fresh = !replay || replay.stimulus !== q.stimulus || replay.trial !== q.trial;
  if (fresh) { drawGrid(q.layout); replay = {stimulus: q.stimulus, trial: q.trial, shown: 0}; }
  for (let k = replay.shown; k <= q.step; k++) {
    showRobot(q.cells, k);
    if (STEP_MS > 0 && k < q.step) await new Promise((done) => setTimeout(done, STEP_MS));
  }
  replay.shown = q.step;
}

function ask(q) {
  const goals = $("goals");
  goals.querySelectorAll("label").forEach((label) => label.remove());
  q.layout.goals.forEach((_, g) => {
    const label = document.createElement("label");
    label.innerHTML = `<input type="radio" name="goal" value="${g}"> ${LETTERS[g]}`;
    goals.appendChild(label);
  });
  $("question").reset();
  $("confidence-value").textContent = "50%";
  $("mode-confidence-value").textContent = "50%";
  $("submit").disabled = true;
  $("question").hidden = false;
  askedAt = performance.now();
}

async function next() {
  const id = await participant();
  const q = await api(`api/participants/${id}/next`);
  current = q;
  if (q.done) {
    $("question").hidden = true; $("grid").hidden = true; $("done").hidden = false;
    $("progress").textContent = `${q.questions} of ${q.questions} answered`;
    return;
  }
  $("progress").textContent = `Episode ${q.trial + 1} of ${q.trials} · question ${q.question + 1} of ${q.questions}`;
  $("question").hidden = true;
  await animate(q);
  ask(q);
}

function chosen(name) {
  const input = document.querySelector(`input[name=${name}]:checked`);
  return input ? input.value : null;
}

$("question").addEventListener("input", () => {
  $("confidence-value").textContent = `${$("confidence").value}%`;
  $("mode-confidence-value").textContent = `${$("mode-confidence").value}%`;
  $("submit").disabled = chosen("goal") === null || chosen("mode") === null;
});

$("question").addEventListener("submit", async (event) => {
  event.preventDefault();
  $("submit").disabled = true;
  const q = current;
  try {
    await api(`api/participants/${await participant()}/answers`, {
      trial: q.trial, step: q.step, stimulus: q.stimulus, goal: Number(chosen("goal")),
      confidence: Number($("confidence").value) / 100, mode: chosen("mode"),
      mode_confidence: Number($("mode-confidence").value) / 100,
      response_ms: Math.round(performance.now() - askedAt)});
    $("message").textContent = "";
  } catch (error) {
    $("message").textContent = error.message;
  }
  await next();
});

next().catch((error) => {
  if (error.status === 404) localStorage.removeItem(KEY);  // a participant of another study: start anew
  $("message").textContent = error.message;
});
