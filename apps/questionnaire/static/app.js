// The DR(eye)VE perceptual experiment (thesis Sec. 3.4) in the browser, with jsPsych.
// Consent, then the server's clips, each followed by the two questions, then a completion code.
// Every answer is sent to the server as soon as it is given. The participant id is kept in
// localStorage, which every tab and window of this browser profile shares: a reload, a second
// tab or a later visit resumes the same participant at its first unanswered clip (or shows its
// completion code) and never registers another one. The page reports when each clip starts and
// ends playing (the server accepts an answer only after a whole play) and when a clip fails to
// load (the participant is told and continues with the next clip).
"use strict";

const ROOT = document.getElementById("experiment");
const STORAGE_KEY = "dreyeve-questionnaire-participant";

const CONSENT_HTML = `
<div class="consent">
  <h2>Driver attention: a perceptual experiment</h2>
  <p>You will watch five short videos recorded from a car. In each, the image is sharp only
  where a driver, or a computer model of one, was looking, and blurred elsewhere. After each
  video you will answer two questions.</p>
  <p>Taking part is voluntary and anonymous: no name, e-mail or other personal detail is asked
  for or stored. The server keeps a random participant number and your answers only, for
  research on driver attention. You may stop at any time by closing this page.</p>
  <p>By clicking <b>I agree</b> you confirm that you have held a driving licence for at least
  three years and consent to your answers being stored and analysed.</p>
</div>`;

class ApiError extends Error {
  constructor(message, status) {
    super(message);
    this.status = status;
  }
}

// Every page the app draws itself uses jsPsych's layout, so all pages share one column.
function show(html) {
  ROOT.innerHTML = `<div class="jspsych-content-wrapper"><div class="jspsych-content">${html}
    </div></div>`;
}

function escapeHtml(text) {
  const div = document.createElement("div");
  div.textContent = String(text);
  return div.innerHTML;
}

// One JSON request; network failures and 5xx are retried when `retry` (answers are idempotent
// on the server; a registration is not, so it is sent once), 4xx are reported at once.
async function api(method, path, body, retry = true) {
  for (let attempt = 0; attempt < (retry ? 4 : 1); attempt++) {
    let response;
    try {
      response = await fetch(path, {
        method,
        headers: body === undefined ? {} : { "Content-Type": "application/json" },
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (err) {
      response = null;
    }
    if (response !== null) {
      const data = await response.json().catch(() => ({}));
      if (response.ok) return data;
      if (response.status < 500) {
        throw new ApiError(data.error || response.statusText, response.status);
      }
    }
    await new Promise((resolve) => setTimeout(resolve, 500 * 2 ** attempt));
  }
  throw new ApiError("The server cannot be reached; please try again later.", 0);
}

async function askConsent() {
  let agreed = false;
  ROOT.innerHTML = "";  // jsPsych adds its own layout column
  const jsPsych = initJsPsych({ display_element: ROOT });
  await jsPsych.run([{
    type: jsPsychHtmlButtonResponse,
    stimulus: CONSENT_HTML,
    choices: ["I agree", "I do not agree"],
    data: { stage: "consent" },
    on_finish: (data) => { agreed = data.response === 0; },
  }]);
  return agreed;
}

async function watchClips(state, config) {
  ROOT.innerHTML = "";  // the consent's column goes; jsPsych adds its own
  const jsPsych = initJsPsych({ display_element: ROOT });
  const total = state.clips.length;
  const timeline = [];
  if (state.answered.length === 0) {
    timeline.push({
      type: jsPsychHtmlButtonResponse,
      stimulus: `<div class="consent"><p>Each video plays once, to its end; the
        <b>Continue</b> button appears when it is over. Then answer both questions.</p></div>`,
      choices: ["Start"],
    });
  }
  const skipped = state.answered.concat(state.failed || []);
  for (const clip of state.clips) {
    if (skipped.includes(clip.trial)) continue;
    let answer = null;
    let failed = false;
    let ended = Promise.resolve(null);
    const event = { participant_id: state.participant_id, trial: clip.trial, clip_id: clip.clip_id };
    const report = (kind, detail) =>
      api("POST", "/api/plays", { ...event, event: kind, ...(detail ? { detail } : {}) })
        .catch(() => null);
    timeline.push({
      type: jsPsychVideoButtonResponse,
      stimulus: [clip.url],
      choices: ["Continue"],
      prompt: `<p class="clip-note">Video ${clip.trial + 1} of ${total}: watch it to the end,
        then continue.</p>`,
      autoplay: true,
      controls: false,
      response_allowed_while_playing: false,
      data: { stage: "video", trial: clip.trial, clip_id: clip.clip_id },
      on_load: () => {
        const video = document.getElementById("jspsych-video-button-response-stimulus");
        // the end is reported no sooner than the clip's duration after the server
        // acknowledged the start, so the server's clock sees a whole play however slowly the
        // start request travelled
        let started = Promise.resolve(null);
        let acknowledged = 0;
        video.addEventListener("play", () => {
          started = report("start").then(() => { acknowledged = performance.now(); });
        });
        video.addEventListener("ended", () => {
          ended = started
            .then(() => new Promise((resolve) => setTimeout(resolve,
              Math.max(0, acknowledged + 1000 * clip.duration_s - performance.now()))))
            .then(() => report("end"));
        });
        const fail = () => {
          if (failed) return;
          failed = true;
          const media = video.error;
          const detail = media ? `MediaError ${media.code}: ${media.message || "no message"}`
            : `${clip.url} could not be loaded`;
          report("error", detail.slice(0, 300));
          const note = document.createElement("div");
          note.id = "clip-error";
          note.className = "error";
          note.innerHTML = `<p>Video ${clip.trial + 1} of ${total} could not be played. The
            problem has been reported to the researchers; please continue with the next
            video.</p>`;
          video.replaceWith(note);
          for (const button of document.querySelectorAll(
            "#jspsych-video-button-response-btngroup button")) {
            button.removeAttribute("disabled");
          }
        };
        // a <source> that cannot be fetched fires "error" on itself (it does not bubble, so
        // listen while capturing); a clip that cannot be decoded fires it on the video
        video.addEventListener("error", fail, true);
        if (video.error) fail();
      },
    });
    const questions = [];
    questions.push({
      type: jsPsychSurveyMultiChoice,
      questions: [
        { name: "safety", prompt: escapeHtml(config.question_safety),
          options: config.safety_labels, required: true, horizontal: true },
        { name: "human", prompt: escapeHtml(config.question_human),
          options: ["Yes", "No"], required: true, horizontal: true },
      ],
      button_label: "Continue",
      data: { stage: "questions", trial: clip.trial, clip_id: clip.clip_id },
      on_finish: (data) => {
        answer = {
          participant_id: state.participant_id,
          trial: clip.trial,
          clip_id: clip.clip_id,
          safety: config.safety_labels.indexOf(data.response.safety) + 1,
          human: data.response.human === "Yes",
          response_ms: Math.max(0, Math.round(data.rt)),
        };
      },
    });
    questions.push({
      type: jsPsychCallFunction,
      async: true,
      func: (done) => {
        ended  // the server counts the clip as watched once its end event has arrived
          .then(() => api("POST", "/api/answers", answer))
          .then(() => done({ saved: true }))
          .catch((err) => {
            jsPsych.abortExperiment(`<p class="error">Your answer could not be saved:
              ${escapeHtml(err.message)}</p><p>Reload the page to try again.</p>`);
          });
      },
    });
    timeline.push({ timeline: questions, conditional_function: () => !failed });
  }
  await jsPsych.run(timeline);
}

function finish(code) {
  show(`<div class="consent"><h2>Thank you!</h2><p>Your answers are stored. Your completion
    code is:</p><p id="completion-code">${escapeHtml(code)}</p></div>`);
}

// The participant this browser holds (localStorage), or null.
async function resume() {
  const saved = localStorage.getItem(STORAGE_KEY);
  if (!saved) return null;
  try {
    return await api("GET", `/api/participants/${encodeURIComponent(saved)}`);
  } catch (err) {
    if (err.status === 404) localStorage.removeItem(STORAGE_KEY);  // another study's id
    if (err.status === 404) return null;
    throw err;
  }
}

async function main() {
  const config = await api("GET", "/api/config");
  let state = null;
  state = await resume();
  if (state && state.completion_code) {
    finish(state.completion_code);
    return;
  }
  if (!state) {
    if (!(await askConsent())) {
      show(`<p id="no-consent">You did not consent, so nothing was recorded. You may close
        this page.</p>`);
      return;
    }
    // another tab of this browser may have registered while this one showed the consent
    state = (await resume()) ||
      await api("POST", "/api/participants", { consent: true }, false);
    if (state.completion_code) {
      finish(state.completion_code);
      return;
    }
    state.answered = state.answered || [];
    state.failed = state.failed || [];
    localStorage.setItem(STORAGE_KEY, state.participant_id);
  }
  await watchClips(state, config);
  const answered = await api("GET", `/api/participants/${encodeURIComponent(state.participant_id)}`);
  if (answered.answered.length + answered.failed.length < answered.clips.length) {
    return;  // aborted: the error is shown
  }
  const done = await api("POST", `/api/participants/${encodeURIComponent(state.participant_id)}/complete`);
  finish(done.completion_code);
}

main().catch((err) => {
  show(`<p class="error">Something went wrong: ${escapeHtml(err.message)}</p>`);
});
