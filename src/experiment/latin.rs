//! Counterbalancing by Latin square: a list that holds every item in each of K conditions is
//! split into K lists, each with every item exactly once, so that across the K lists every item
//! appears once in each condition (and within a list each condition holds the same number of
//! items, when K divides their number). Item i goes, in list j (0-based), to condition
//! (i + j) mod K, items and conditions in the order they first appear — the layout of McGurk and
//! speech-in-noise designs, where one participant must not hear an item twice.
//!
//! The item of a row is its `item` cell (default: its `script`); its condition its `condition`
//! cell (default: every condition cell of the row, and whether the sound is dubbed). The lists are
//! written as `list_1.csv` … beside the manifest, in the columns of the PsychoPy conditions file.

use std::path::{Path, PathBuf};

use super::export::Table;
use super::manifest::write_atomic;
use super::ExperimentError;

/// The rows of each of the `k` lists (indices into the labels given), in item order.
pub fn assign(
    items: &[String],
    conditions: &[String],
    k: usize,
) -> Result<Vec<Vec<usize>>, String> {
    if k < 2 {
        return Err(format!(
            "--latin-square {k}: a Latin square needs at least 2 conditions"
        ));
    }
    let first_order = |labels: &[String]| {
        let mut seen: Vec<String> = Vec::new();
        for l in labels {
            if !seen.contains(l) {
                seen.push(l.clone());
            }
        }
        seen
    };
    let item_names = first_order(items);
    let cond_names = first_order(conditions);
    if cond_names.len() != k {
        return Err(format!(
            "--latin-square {k} needs {k} conditions; the list has {}: {}",
            cond_names.len(),
            cond_names.join(" | ")
        ));
    }
    // cell[i][c]: the row of item i in condition c.
    let mut cell = vec![vec![None; k]; item_names.len()];
    for (row, (item, cond)) in items.iter().zip(conditions).enumerate() {
        let i = item_names.iter().position(|n| n == item).unwrap_or(0);
        let c = cond_names.iter().position(|n| n == cond).unwrap_or(0);
        if let Some(other) = cell[i][c] {
            return Err(format!(
                "item `{item}` is in condition `{cond}` twice (data rows {} and {})",
                other + 1,
                row + 1
            ));
        }
        cell[i][c] = Some(row);
    }
    for (i, name) in item_names.iter().enumerate() {
        let missing: Vec<&str> = (0..k)
            .filter(|&c| cell[i][c].is_none())
            .map(|c| cond_names[c].as_str())
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "item `{name}` has no row in condition {}: a Latin square needs every item in every condition",
                missing.join(", ")
            ));
        }
    }
    Ok((0..k)
        .map(|j| {
            (0..item_names.len())
                .filter_map(|i| cell[i][(i + j) % k])
                .collect()
        })
        .collect())
}

/// The item and condition labels of each row of a conditions table (see the module's header).
pub fn labels(table: &Table) -> (Vec<String>, Vec<String>) {
    let has = |c: &str| table.columns.iter().any(|n| n == c);
    let mut items = Vec::new();
    let mut conds = Vec::new();
    // What makes a condition when the list names none: every condition cell, less the labels,
    // the files and the seeds that differ from row to row anyway; a dubbed row is marked.
    let skip = [
        "stimulus",
        "id",
        "script",
        "audio",
        "speaker",
        "item",
        "condition",
        "noise_seed",
        "seed",
    ];
    for r in 0..table.rows.len() {
        items.push(if has("item") && !table.cell(r, "item").is_empty() {
            table.cell(r, "item").to_string()
        } else {
            table.cell(r, "script").to_string()
        });
        conds.push(
            if has("condition") && !table.cell(r, "condition").is_empty() {
                table.cell(r, "condition").to_string()
            } else {
                let mut parts: Vec<String> = table
                    .columns
                    .iter()
                    .filter(|c| !skip.contains(&c.as_str()))
                    .map(|c| format!("{c}={}", table.cell(r, c)))
                    .collect();
                if !table.cell(r, "audio").is_empty() {
                    parts.push("dubbed".into());
                }
                parts.join(" ")
            },
        );
    }
    (items, conds)
}

/// The counterbalanced lists: each list's name and table, and the files written.
pub type Lists = (Vec<(String, Table)>, Vec<PathBuf>);

/// Splits `table` into `k` lists and writes them as `list_1.csv` … into `dir`, with `item`,
/// `condition` and `list` columns; returns each list's name and table.
pub fn write_lists(dir: &Path, table: &Table, k: usize) -> Result<Lists, ExperimentError> {
    let (items, conds) = labels(table);
    let lists = assign(&items, &conds, k).map_err(ExperimentError::Invalid)?;
    let mut columns = table.columns.clone();
    for c in ["item", "condition", "list"] {
        if !columns.iter().any(|n| n == c) {
            columns.push(c.into());
        }
    }
    let mut out = Vec::new();
    let mut files = Vec::new();
    for (j, rows) in lists.iter().enumerate() {
        let name = format!("list_{}", j + 1);
        let t = Table {
            columns: columns.clone(),
            rows: rows
                .iter()
                .map(|&r| {
                    columns
                        .iter()
                        .map(|c| match c.as_str() {
                            "item" => items[r].clone(),
                            "condition" => conds[r].clone(),
                            "list" => (j + 1).to_string(),
                            other => table.cell(r, other).to_string(),
                        })
                        .collect()
                })
                .collect(),
        };
        let p = dir.join(format!("{name}.csv"));
        write_atomic(&p, t.to_csv().as_bytes())?;
        files.push(p);
        out.push((name, t));
    }
    Ok((out, files))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn every_item_once_per_list_and_once_in_each_condition_across_lists() {
        // 6 items × 3 conditions, rows in any order.
        let mut items = Vec::new();
        let mut conds = Vec::new();
        for c in ["quiet", "snr0", "snr-6"] {
            for i in 0..6 {
                items.push(format!("w{i}"));
                conds.push(c.to_string());
            }
        }
        let lists = assign(&items, &conds, 3).unwrap();
        assert_eq!(lists.len(), 3);
        let mut seen = std::collections::HashSet::new();
        for l in &lists {
            assert_eq!(l.len(), 6);
            let its: std::collections::HashSet<_> = l.iter().map(|&r| &items[r]).collect();
            assert_eq!(its.len(), 6, "each item once in a list");
            for c in ["quiet", "snr0", "snr-6"] {
                assert_eq!(l.iter().filter(|&&r| conds[r] == c).count(), 2, "balanced");
            }
            for &r in l {
                assert!(seen.insert((items[r].clone(), conds[r].clone())));
            }
        }
        assert_eq!(
            seen.len(),
            18,
            "every item in every condition over the lists"
        );
        // Item 0 is in condition 0 in list 1, condition 1 in list 2 …
        assert_eq!(lists[0][0], 0);
        assert_eq!(lists[1][0], 6);
        assert_eq!(lists[1][1], 12 + 1);
    }

    #[test]
    fn incomplete_designs_are_refused() {
        let items = s(&["a", "a", "b"]);
        let conds = s(&["x", "y", "x"]);
        let e = assign(&items, &conds, 2).unwrap_err();
        assert!(e.contains("item `b`") && e.contains('y'), "{e}");
        let e = assign(&s(&["a", "a"]), &s(&["x", "x"]), 2).unwrap_err();
        assert!(e.contains("needs 2 conditions"), "{e}");
        let e = assign(&s(&["a", "a", "a"]), &s(&["x", "y", "y"]), 2).unwrap_err();
        assert!(e.contains("twice"), "{e}");
        assert!(assign(&s(&["a"]), &s(&["x"]), 1).is_err());
    }
}
