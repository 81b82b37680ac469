//! Experiments that run as they are, written beside the stimuli of a finished list:
//!
//! - **PsychoPy**: `conditions.csv`, a conditions file that Builder loads (a `stimulus` column
//!   with the video's path relative to the folder, the `id`, then every column of the list, with
//!   the resolved value of each condition), and `play_psychopy.py`, a Coder script that plays the
//!   videos in the list's order or a seeded random order with one keyboard response per trial.
//! - **jsPsych**: `index.html` with `timeline.json` (the same rows), which preloads the videos,
//!   plays each with one keyboard response and saves the results as CSV; it runs from a local
//!   web server (`python3 -m http.server` in the folder). jsPsych itself is copied into
//!   `jspsych/` with its licences from where `scripts/setup-jspsych` staged it; without it the
//!   page says how to get it.
//!
//! The columns are carried generically: whatever columns the list has go through, so a new
//! condition column needs nothing here.

use std::path::{Path, PathBuf};

use super::manifest::{write_atomic, Manifest};
use super::stimuli::StimulusList;
use super::{csv, sha256_hex, ExperimentError};

/// What `--export` can write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Export {
    PsychoPy,
    JsPsych,
}

/// `psychopy` or `jspsych`.
pub fn parse_export(s: &str) -> Result<Export, String> {
    match s.trim().to_ascii_lowercase().as_str() {
        "psychopy" => Ok(Export::PsychoPy),
        "jspsych" => Ok(Export::JsPsych),
        o => Err(format!("export `{o}` is not psychopy or jspsych")),
    }
}

/// `psychopy,jspsych` (either or both).
pub fn parse_exports(s: &str) -> Result<Vec<Export>, String> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let e = parse_export(part)?;
        if !out.contains(&e) {
            out.push(e);
        }
    }
    if out.is_empty() {
        return Err("--export needs psychopy, jspsych or both (psychopy,jspsych)".into());
    }
    Ok(out)
}

/// The versions of jsPsych and its plugins the page is written for (those `scripts/setup-jspsych`
/// installs).
pub const JSPSYCH_PACKAGES: [(&str, &str); 4] = [
    ("jspsych", "8.3.0"),
    ("@jspsych/plugin-preload", "2.1.0"),
    ("@jspsych/plugin-html-keyboard-response", "2.1.0"),
    ("@jspsych/plugin-video-keyboard-response", "2.2.0"),
];

/// The files the page loads from `jspsych/`, as `scripts/setup-jspsych` stages them.
pub const JSPSYCH_FILES: [&str; 6] = [
    "jspsych.js",
    "jspsych.css",
    "plugin-preload.js",
    "plugin-html-keyboard-response.js",
    "plugin-video-keyboard-response.js",
    "LICENSES.txt",
];

pub const CONDITIONS_NAME: &str = "conditions.csv";
pub const PSYCHOPY_SCRIPT_NAME: &str = "play_psychopy.py";
pub const TIMELINE_NAME: &str = "timeline.json";
pub const PAGE_NAME: &str = "index.html";

/// One row per stimulus, in the list's order, with named columns.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// The cell of `row` in column `name` ("" when there is no such column).
    pub fn cell(&self, row: usize, name: &str) -> &str {
        self.columns
            .iter()
            .position(|c| c == name)
            .and_then(|i| self.rows.get(row)?.get(i))
            .map(String::as_str)
            .unwrap_or("")
    }

    /// The table as CSV text.
    pub fn to_csv(&self) -> String {
        let mut s = csv::format_row(&self.columns);
        for r in &self.rows {
            s.push_str(&csv::format_row(r));
        }
        s
    }

    /// The rows as JSON trials for the page: `{"stimulus": …, "data": {column: value, …}}`.
    pub fn to_timeline(&self) -> serde_json::Value {
        let trials: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| {
                let data: serde_json::Map<String, serde_json::Value> = self
                    .columns
                    .iter()
                    .zip(r)
                    .map(|(c, v)| (c.clone(), serde_json::Value::String(v.clone())))
                    .collect();
                serde_json::json!({
                    "stimulus": self.columns.iter().zip(r).find(|(c, _)| *c == "stimulus").map(|(_, v)| v.clone()),
                    "data": data,
                })
            })
            .collect();
        serde_json::Value::Array(trials)
    }
}

/// The conditions table of a list whose stimuli are all in `manifest`: `stimulus` (the file,
/// relative to the experiment directory), `id`, then the list's own columns in its order, then
/// the conditions the list left to their defaults. A condition's cell is its resolved value
/// (`size` 640x480 when the list left it empty); other cells are as the list wrote them.
pub fn conditions_table(
    list: &StimulusList,
    manifest: &Manifest,
) -> Result<Table, ExperimentError> {
    let bytes = std::fs::read(&list.path).map_err(|e| ExperimentError::io(&list.path, e))?;
    if sha256_hex(&bytes) != list.sha256 {
        return Err(ExperimentError::Invalid(format!(
            "{} changed while the stimuli were made; run the list again",
            list.path.display()
        )));
    }
    let text = String::from_utf8_lossy(&bytes);
    let records = csv::parse(&text).map_err(|(line, reason)| ExperimentError::Csv {
        path: list.path.clone(),
        line,
        reason,
    })?;
    let Some((header, data)) = records.split_first() else {
        return Err(ExperimentError::Invalid(format!(
            "{} has no header",
            list.path.display()
        )));
    };
    let mut columns: Vec<String> = vec!["stimulus".into(), "id".into()];
    columns.extend(header.cells.iter().filter(|c| *c != "id").cloned());
    let mut rows = Vec::new();
    for (i, row) in list.rows.iter().enumerate() {
        let s = row
            .as_ref()
            .map_err(|e| ExperimentError::Invalid(format!("no export: the list's {e}")))?;
        let entry = manifest
            .entries
            .iter()
            .find(|e| e.id == s.id)
            .ok_or_else(|| {
                ExperimentError::Invalid(format!(
                    "no export: row {} ({}) has not been made (it is not in the manifest)",
                    s.row(),
                    s.id
                ))
            })?;
        let cond = s.condition_cells();
        for (name, _) in &cond {
            if !columns.iter().any(|c| c == name) {
                columns.push((*name).to_string());
            }
        }
        let raw = data.get(i).map(|r| r.cells.as_slice()).unwrap_or(&[]);
        let cells: Vec<String> = columns
            .iter()
            .map(|c| match c.as_str() {
                "stimulus" => entry.output.clone(),
                "id" => s.id.clone(),
                name => cond
                    .iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| v.clone())
                    .or_else(|| {
                        header
                            .cells
                            .iter()
                            .position(|h| h == name)
                            .and_then(|k| raw.get(k).cloned())
                    })
                    .unwrap_or_default(),
            })
            .collect();
        rows.push(cells);
    }
    // Rows made before a column was added lack its cell.
    for r in &mut rows {
        r.resize(columns.len(), String::new());
    }
    Ok(Table { columns, rows })
}

/// Where `scripts/setup-jspsych` staged jsPsych for this binary: `TALKINGHEAD_JSPSYCH`, else
/// `jspsych/dist` in the target directory the binary was built in, else the source tree's
/// `target/jspsych/dist`.
pub fn find_jspsych() -> Option<PathBuf> {
    let has_all = |d: &Path| JSPSYCH_FILES.iter().all(|f| d.join(f).is_file());
    if let Some(d) = std::env::var_os("TALKINGHEAD_JSPSYCH") {
        return Some(PathBuf::from(d)).filter(|d| has_all(d));
    }
    let mut candidates = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        // target/<profile>/talkinghead (or target/<profile>/deps/… for tests).
        for up in exe.ancestors().skip(1).take(3) {
            candidates.push(up.join("jspsych/dist"));
        }
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("target/jspsych/dist"));
    candidates.into_iter().find(|d| has_all(d))
}

/// What an export wrote.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Written {
    pub files: Vec<PathBuf>,
    /// False when jsPsych was not found to copy (the page then says how to get it).
    pub jspsych_copied: bool,
}

/// Writes `kinds` into `dir` from `table`; `lists` are extra tables (the lists of a Latin
/// square, named `list_1` …) that the page and the script can run instead of the whole table.
/// `jspsych` is where jsPsych's staged files are (see [`find_jspsych`]).
pub fn write_exports(
    dir: &Path,
    table: &Table,
    lists: &[(String, Table)],
    kinds: &[Export],
    jspsych: Option<&Path>,
) -> Result<Written, ExperimentError> {
    check_names(table)?;
    let mut w = Written::default();
    let put = |name: &str, bytes: &[u8], w: &mut Written| -> Result<(), ExperimentError> {
        let p = dir.join(name);
        write_atomic(&p, bytes)?;
        w.files.push(p);
        Ok(())
    };
    for kind in kinds {
        match kind {
            Export::PsychoPy => {
                put(CONDITIONS_NAME, table.to_csv().as_bytes(), &mut w)?;
                put(PSYCHOPY_SCRIPT_NAME, PSYCHOPY_SCRIPT.as_bytes(), &mut w)?;
            }
            Export::JsPsych => {
                let json = |t: &Table| {
                    serde_json::to_string_pretty(&t.to_timeline()).unwrap_or_default() + "\n"
                };
                put(TIMELINE_NAME, json(table).as_bytes(), &mut w)?;
                for (name, t) in lists {
                    put(&format!("timeline_{name}.json"), json(t).as_bytes(), &mut w)?;
                }
                put(PAGE_NAME, page().as_bytes(), &mut w)?;
                if let Some(src) = jspsych {
                    let dst = dir.join("jspsych");
                    std::fs::create_dir_all(&dst).map_err(|e| ExperimentError::io(&dst, e))?;
                    for f in JSPSYCH_FILES {
                        let to = dst.join(f);
                        std::fs::copy(src.join(f), &to).map_err(|e| ExperimentError::io(&to, e))?;
                        w.files.push(to);
                    }
                    w.jspsych_copied = true;
                }
            }
        }
    }
    Ok(w)
}

/// PsychoPy takes a conditions file's header as variable names: they must be identifiers.
fn check_names(table: &Table) -> Result<(), ExperimentError> {
    for c in &table.columns {
        let ok = c
            .chars()
            .next()
            .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
            && c.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_');
        if !ok {
            return Err(ExperimentError::Invalid(format!(
                "column `{c}` is not a name PsychoPy accepts (letters, digits and `_`)"
            )));
        }
    }
    Ok(())
}

/// The page: everything it needs comes from the timeline JSON and `jspsych/`.
fn page() -> String {
    let packages: Vec<String> = JSPSYCH_PACKAGES
        .iter()
        .map(|(n, v)| format!("{n}@{v}"))
        .collect();
    PAGE.replace("{{PACKAGES}}", &packages.join(" "))
}

const PAGE: &str = r#"<!doctype html>
<!-- Written by `talkinghead experiment --export jspsych`. Serve this folder (python3 -m
     http.server 8000, then open http://127.0.0.1:8000/); URL options:
       ?list=list_2         one list of a Latin square (timeline_list_2.json) instead of all
       ?order=random&seed=7 a seeded random order (default: the list's order)
       ?participant=P01     names the results file (results_P01.csv)
       ?keys=f,j            the keys that answer (default: any key)
     One trial per video: it plays once and the first key pressed ends the trial. The results
     (one row per trial: every column of the list, the key, its reaction time from the video's
     start in ms) are saved as CSV by the browser at the end. -->
<html lang="en">
<head>
<meta charset="utf-8">
<title>loading</title>
<link rel="stylesheet" href="jspsych/jspsych.css">
<script src="jspsych/jspsych.js"></script>
<script src="jspsych/plugin-preload.js"></script>
<script src="jspsych/plugin-html-keyboard-response.js"></script>
<script src="jspsych/plugin-video-keyboard-response.js"></script>
<style>body { background: #808080; }</style>
</head>
<body>
<script>
function fail(html) {
  document.body.innerHTML = '<div style="max-width: 40em; margin: 3em auto; font: 16px sans-serif">' + html + '</div>';
  document.title = 'error';
}
async function main() {
  if (typeof initJsPsych === 'undefined') {
    fail('<p>jsPsych is not in the <code>jspsych/</code> folder beside this page.</p>' +
      '<p>In the talkinghead source, run <code>scripts/setup-jspsych</code> and export again; or ' +
      '<code>npm install {{PACKAGES}}</code> and copy into <code>jspsych/</code> each package\'s ' +
      '<code>dist/index.browser.min.js</code> as <code>jspsych.js</code>, ' +
      '<code>plugin-preload.js</code>, <code>plugin-html-keyboard-response.js</code> and ' +
      '<code>plugin-video-keyboard-response.js</code>, with <code>jspsych/css/jspsych.css</code>.</p>');
    return;
  }
  const q = new URLSearchParams(location.search);
  const list = q.get('list');
  if (list !== null && !/^[A-Za-z0-9_]+$/.test(list)) { fail('<p>list must be a name like list_2</p>'); return; }
  const file = list ? 'timeline_' + list + '.json' : 'timeline.json';
  let trials;
  try {
    const r = await fetch(file);
    if (!r.ok) throw new Error(r.status + ' ' + r.statusText);
    trials = await r.json();
  } catch (e) {
    fail('<p>Cannot read ' + file + ' (' + e.message + '). Serve this folder from a web server, ' +
      'e.g. <code>python3 -m http.server</code> in it, and open the page from there.</p>');
    return;
  }
  const participant = q.get('participant') || String(Date.now());
  const keys = q.get('keys') ? q.get('keys').split(',') : 'ALL_KEYS';
  const jsPsych = initJsPsych({
    on_finish: () => {
      jsPsych.data.get().filter({ trial_type: 'video-keyboard-response' })
        .localSave('csv', 'results_' + participant + '.csv');
      document.body.innerHTML = '<p style="font: 20px sans-serif; text-align: center; margin-top: 3em">' +
        'Thank you. The results are saved as results_' + participant + '.csv.</p>';
      document.title = 'finished';
    },
  });
  if (q.get('order') === 'random') {
    if (q.get('seed') === null) { fail('<p>order=random needs a seed (e.g. &amp;seed=7)</p>'); return; }
    jsPsych.randomization.setSeed(q.get('seed'));
    trials = jsPsych.randomization.shuffle(trials);
  }
  const size = (t) => (t.data.size || '').split('x').map(Number);
  jsPsych.run([
    { type: jsPsychPreload, video: trials.map((t) => t.stimulus),
      message: 'Loading the videos…', error_message: 'A video could not be loaded.' },
    { type: jsPsychHtmlKeyboardResponse, choices: [' '],
      stimulus: '<p style="font: 20px sans-serif">Press the space bar to start.</p>',
      on_load: () => { document.title = 'ready'; } },
    ...trials.map((t, k) => ({
      type: jsPsychVideoKeyboardResponse,
      stimulus: [t.stimulus],
      width: size(t)[0] || null,
      height: size(t)[1] || null,
      choices: keys,
      autoplay: true,
      controls: false,
      response_ends_trial: true,
      trial_ends_after_video: false,
      response_allowed_while_playing: true,
      data: Object.assign({ trial_index_in_list: k + 1, participant: participant,
                            order: q.get('order') || 'list', seed: q.get('seed') || '',
                            list: list || 'all' }, t.data),
      on_load: () => { document.title = 'trial ' + (k + 1); },
    })),
  ]);
}
main();
</script>
</body>
</html>
"#;

const PSYCHOPY_SCRIPT: &str = r#"#!/usr/bin/env python3
"""Plays the stimuli of a talkinghead experiment in PsychoPy, one keyboard response per trial.

Written by `talkinghead experiment --export psychopy` beside the videos and conditions.csv,
which PsychoPy Builder also loads as a loop's conditions file (the `stimulus` column is the
video, relative to this folder).

    python3 play_psychopy.py                           # conditions.csv in the list's order
    python3 play_psychopy.py --order random --seed 7   # a seeded random order
    python3 play_psychopy.py --conditions list_2.csv   # one list of a Latin square

Each video plays once; the first key pressed (any key, or one of --keys) ends the trial. The
results go to data/<participant>_<conditions>.csv: one row per trial with every column of the
conditions file, the key and its reaction time in seconds from the video's first frame.
"""
import argparse
import os

from psychopy import core, data, visual
from psychopy.hardware import keyboard

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", default="conditions.csv", help="conditions file (in this folder)")
    ap.add_argument("--order", choices=["list", "random"], default="list")
    ap.add_argument("--seed", type=int, help="seed of the random order")
    ap.add_argument("--participant", default="p01")
    ap.add_argument("--keys", default="", help="keys that answer, e.g. f,j (default: any)")
    ap.add_argument("--fullscreen", action="store_true")
    a = ap.parse_args()
    if a.order == "random" and a.seed is None:
        ap.error("--order random needs --seed N, so that the order can be made again")

    conditions = data.importConditions(os.path.join(HERE, a.conditions))
    trials = data.TrialHandler(
        conditions, nReps=1, method="sequential" if a.order == "list" else "random", seed=a.seed
    )
    name = os.path.splitext(os.path.basename(a.conditions))[0]
    out = os.path.join(HERE, "data", "%s_%s" % (a.participant, name))
    os.makedirs(os.path.dirname(out), exist_ok=True)
    exp = data.ExperimentHandler(
        name="talkinghead",
        extraInfo={"participant": a.participant, "order": a.order, "seed": a.seed},
        dataFileName=out,
        savePickle=False,
        saveWideText=False,
    )
    exp.addLoop(trials)

    sizes = [tuple(int(v) for v in str(c["size"]).split("x")) for c in conditions]
    win = visual.Window(
        size=(max(800, max(w for w, _ in sizes)), max(600, max(h for _, h in sizes))),
        fullscr=a.fullscreen,
        color="grey",
        units="pix",
    )
    kb = keyboard.Keyboard()
    keys = [k for k in a.keys.split(",") if k]
    visual.TextStim(win, text="Press the space bar to start.", height=24).draw()
    win.flip()
    if kb.waitKeys(keyList=["space", "escape"])[0].name == "escape":
        core.quit()

    for trial in trials:
        w, h = (int(v) for v in str(trial["size"]).split("x"))
        movie = visual.MovieStim(
            win, os.path.join(HERE, trial["stimulus"]), size=(w, h), loop=False, noAudio=False
        )
        kb.clearEvents()
        movie.play()
        win.callOnFlip(kb.clock.reset)
        key = None
        while key is None:
            if not movie.isFinished:
                movie.draw()
            win.flip()
            for k in kb.getKeys(keyList=(keys + ["escape"]) if keys else None, waitRelease=False):
                if k.name == "escape":
                    exp.saveAsWideText(out + ".csv", delim=",")
                    core.quit()
                key = k
                break
        movie.stop()
        trials.addData("response", key.name)
        trials.addData("rt", key.rt)
        exp.nextEntry()

    exp.saveAsWideText(out + ".csv", delim=",")
    win.close()
    core.quit()


if __name__ == "__main__":
    main()
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exports_parse() {
        assert_eq!(
            parse_exports("psychopy, jspsych").unwrap(),
            [Export::PsychoPy, Export::JsPsych]
        );
        assert_eq!(parse_exports("JsPsych").unwrap(), [Export::JsPsych]);
        assert!(parse_exports("eprime").unwrap_err().contains("eprime"));
        assert!(parse_exports("").is_err());
    }

    #[test]
    fn names_psychopy_refuses_are_refused() {
        let t = Table {
            columns: vec!["stimulus".into(), "bad name".into()],
            rows: vec![],
        };
        assert!(check_names(&t)
            .unwrap_err()
            .to_string()
            .contains("bad name"));
    }

    #[test]
    fn the_page_names_the_pinned_packages() {
        let p = page();
        assert!(p.contains("jspsych@8.3.0 @jspsych/plugin-preload@2.1.0"));
        assert!(!p.contains("{{"));
    }
}
