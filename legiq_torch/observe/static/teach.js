// The teach page: a person starts a session, lets the agent make a few moves at a time and labels each
// shown move right or wrong; the grid shows the agent's greedy move per cell and the advice it holds.
// The session id lives in sessionStorage, so a reload shows the same session (while the server runs).
"use strict";
const KEY = "legiq-teach-session";
const ARROWS = ["↑", "↓", "←", "→"];  // the actions 0 up, 1 down, 2 left, 3 right
const MOVE_NAMES = ["up", "down", "left", "right"];
const LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ";
const $ = (id) => document.getElementById(id);
let session = null;  // {id, layout, settings, state}
let options = null;

function where(cell) {
  const size = session.layout.size;
  return `(${Math.floor(cell / size)}, ${cell % size})`;
}

// The advice row the page shows: the episode's target goal (modified) or the one row (original).
function shownRow(state) {
  return state.greedy.length > 1 && state.target >= 0 ? state.target : 0;
}

function drawAgent() {
  const {layout, state} = session;
  const row = shownRow(state);
  const grid = $("grid");
  grid.style.gridTemplateColumns = `repeat(${layout.size}, 1fr)`;
  grid.replaceChildren(...Array.from({length: layout.size * layout.size}, (_, cell) => {
    const div = document.createElement("div");
    div.className = "cell";
    div.dataset.cell = cell;
    const goal = layout.goals.indexOf(cell);
    if (layout.walls.includes(cell)) div.classList.add("wall");
    else if (goal >= 0) { div.classList.add("goal"); div.textContent = LETTERS[goal]; }
    else {
      if (cell === layout.start) div.classList.add("start");
      const best = state.greedy[row][cell];
      const arrow = document.createElement("span");
      arrow.className = "arrow";
      arrow.textContent = best >= 0 ? ARROWS[best] : "";
      div.appendChild(arrow);
      const taught = state.advice[row][cell].reduce((sum, delta) => sum + Math.abs(delta), 0);
      if (taught) {
        const mark = document.createElement("span");
        mark.className = "taught";
        mark.textContent = state.advice[row][cell].map((d, a) => d ? `${ARROWS[a]}${d > 0 ? "+" : ""}${d}` : "")
          .join(" ").trim();
        div.appendChild(mark);
      }
    }
    if (cell === state.cell) div.classList.add("robot");
    return div;
  }));
  const target = state.target >= 0 && state.step > 0 && state.greedy.length > 1 ? ` · heading for ${LETTERS[state.target]}` : "";
  $("status").textContent = state.done ? `Learned all ${state.episodes} episodes · ${state.labels} labels` :
    `Episode ${state.episode + 1} of ${state.episodes} · step ${state.step}${target} · ` +
    `${state.moves} moves · ${state.labels} labels`;
  $("advance").disabled = state.done;
  drawAdvice();
}

function drawAdvice() {
  const body = $("advice").querySelector("tbody");
  body.replaceChildren();
  session.state.advice.forEach((rows, goal) => rows.forEach((deltas, cell) => deltas.forEach((delta, action) => {
    if (!delta) return;
    const tr = document.createElement("tr");
    tr.dataset.cell = cell; tr.dataset.action = action; tr.dataset.goal = goal;
    const goalName = session.state.advice.length > 1 ? LETTERS[goal] : "any";
    for (const text of [where(cell), goalName, MOVE_NAMES[action], delta]) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.appendChild(td);
    }
    body.appendChild(tr);
  })));
}

function showMove(move) {
  const li = document.createElement("li");
  li.value = move.move + 1;
  li.dataset.move = move.move;
  li.dataset.cell = move.cell;
  li.dataset.action = move.action;
  const entered = move.goal_entered >= 0 ? `, reached ${LETTERS[move.goal_entered]}` : "";
  li.append(`episode ${move.episode + 1}, step ${move.step + 1}: ${where(move.cell)} ${MOVE_NAMES[move.action]}` +
            `${move.explore ? " (trying out)" : ""}${entered} `);
  for (const [text, right] of [["right", true], ["wrong", false]]) {
    const button = document.createElement("button");
    button.type = "button";
    button.className = text;
    button.textContent = text;
    button.addEventListener("click", () => label(li, move.move, right));
    li.appendChild(button);
  }
  const verdict = document.createElement("span");
  verdict.className = "verdict";
  li.appendChild(verdict);
  if (move.labelled !== undefined && move.labelled !== null) markLabelled(li, move.labelled);
  $("moves").appendChild(li);
  li.scrollIntoView({block: "nearest"});
}

function markLabelled(li, right) {
  li.classList.add("labelled");
  li.dataset.labelled = right ? "right" : "wrong";
  li.querySelector(".verdict").textContent = right ? "✓ right" : "✗ wrong";
}

async function label(li, move, right) {
  try {
    const answer = await api(`api/sessions/${session.id}/labels`, {move, right});
    session.state = answer.state;
    markLabelled(li, right);
    drawAgent();
    $("message").textContent = "";
  } catch (error) {
    $("message").textContent = error.message;
  }
}

function begin(data) {
  session = {id: data.session, layout: data.layout, settings: data.settings, state: data.state};
  sessionStorage.setItem(KEY, data.session);
  $("setup").hidden = true;
  $("teaching").hidden = false;
  $("moves").replaceChildren();
  (data.moves || []).forEach(showMove);
  drawAgent();
}

function fillSizes() {
  const sizes = options.tasks[$("task").value];
  $("size").replaceChildren(...sizes.map((size) => new Option(`${size} × ${size}`, size)));
}

async function setUp() {
  options = await api("api/options");
  $("task").replaceChildren(...Object.keys(options.tasks).map((task) => new Option(task, task)));
  $("algorithm").replaceChildren(...options.algorithms.map((name) => new Option(name, name)));
  $("consistency").value = options.consistency;
  $("steps").max = options.max_steps;
  fillSizes();
  $("start").disabled = false;
  const stored = sessionStorage.getItem(KEY);
  if (stored) {
    try { begin(await api(`api/sessions/${stored}`)); } catch (error) {
      sessionStorage.removeItem(KEY);  // a session of a server that has restarted: start anew
      $("message").textContent = error.message;
    }
  }
}

$("task").addEventListener("change", fillSizes);

$("setup").addEventListener("submit", async (event) => {
  event.preventDefault();
  try {
    begin(await api("api/sessions", {task: $("task").value, size: Number($("size").value),
      algorithm: $("algorithm").value, seed: Number($("seed").value), consistency: Number($("consistency").value)}));
    $("message").textContent = "";
  } catch (error) {
    $("message").textContent = error.message;
  }
});

$("stepping").addEventListener("submit", async (event) => {
  event.preventDefault();
  $("advance").disabled = true;
  try {
    const answer = await api(`api/sessions/${session.id}/steps`, {steps: Number($("steps").value)});
    answer.moves.forEach(showMove);
    session.state = answer.state;
    $("message").textContent = "";
  } catch (error) {
    $("message").textContent = error.message;
  }
  drawAgent();
});

$("restart").addEventListener("click", () => {
  sessionStorage.removeItem(KEY);
  session = null;
  $("teaching").hidden = true;
  $("setup").hidden = false;
});

setUp().catch((error) => { $("message").textContent = error.message; });
