//! The experiment files of before `[algorithm]`: one `[ppo]` table held PPO's
//! hyper-parameters, the run's budget, cadence and threads, and the hidden width. Each old
//! field has a new home ([`new_home`]); old files, shipped run configs and `--set ppo.…`
//! overrides are rewritten into the new form before anything reads them.

/// Old `[ppo]` fields that are not PPO's own, and where they live now.
pub const MOVED: &[(&str, &str)] = &[
    ("total_timesteps", "run.total_timesteps"),
    ("checkpoint_every", "run.checkpoint_every"),
    ("checkpoint_every_s", "run.checkpoint_every_s"),
    ("eval_every", "run.eval_every"),
    ("eval_episodes", "run.eval_episodes"),
    ("threads", "run.threads"),
    ("hidden_units", "network.hidden"),
];

/// The new dotted home of the old `ppo.<field>`, and its value there (`hidden_units = h`
/// becomes `network.hidden = [h, h]`, the two layers it always meant).
pub fn new_home(field: &str, value: toml::Value) -> (String, toml::Value) {
    match MOVED.iter().find(|(old, _)| *old == field) {
        Some((_, "network.hidden")) => (
            "network.hidden".into(),
            toml::Value::Array(vec![value.clone(), value]),
        ),
        Some((_, new)) => (new.to_string(), value),
        None => (format!("algorithm.ppo.{field}"), value),
    }
}

/// An override key in its new form: `ppo.<field>` moves ([`new_home`]), others stay.
pub fn translate_key(key: &str, value: toml::Value) -> (String, toml::Value) {
    match key.strip_prefix("ppo.") {
        Some(field) if !field.contains('.') => new_home(field, value),
        // No old field was a table: a deeper key is PPO's, where serde names what is wrong.
        Some(deeper) => (format!("algorithm.ppo.{deeper}"), value),
        None => (key.to_string(), value),
    }
}

/// Moves an old `[ppo]` table's fields to their new homes. A field given in both forms is
/// an error naming both.
pub fn upgrade(table: &mut toml::Table) -> Result<(), String> {
    let Some(old) = table.remove("ppo") else {
        return Ok(());
    };
    let toml::Value::Table(old) = old else {
        return Err("`ppo` must be a table ([ppo])".into());
    };
    for (field, value) in old {
        let (path, value) = new_home(&field, value);
        let parts: Vec<&str> = path.split('.').collect();
        let mut node = &mut *table;
        for part in &parts[..parts.len() - 1] {
            let entry = node
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            node = entry
                .as_table_mut()
                .ok_or_else(|| format!("`{part}` must be a table to take `ppo.{field}`"))?;
        }
        let last = parts[parts.len() - 1];
        if node.contains_key(last) {
            return Err(format!(
                "`ppo.{field}` (the old form) and `{path}` are both set: keep `{path}` only"
            ));
        }
        node.insert(last.to_string(), value);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_old_field_moves_to_its_home_and_a_double_is_refused() {
        let mut t: toml::Table = toml::from_str(
            "[ppo]\ntotal_timesteps = 5\nhidden_units = 32\nnum_envs = 4\nthreads = 1\n",
        )
        .unwrap();
        upgrade(&mut t).unwrap();
        let want: toml::Table = toml::from_str(
            "[run]\ntotal_timesteps = 5\nthreads = 1\n[network]\nhidden = [32, 32]\n\
             [algorithm.ppo]\nnum_envs = 4\n",
        )
        .unwrap();
        assert_eq!(t, want);
        let mut both: toml::Table =
            toml::from_str("[ppo]\nnum_envs = 4\n[algorithm.ppo]\nnum_envs = 8\n").unwrap();
        let e = upgrade(&mut both).unwrap_err();
        assert!(
            e.contains("ppo.num_envs") && e.contains("algorithm.ppo.num_envs"),
            "{e}"
        );
        assert_eq!(
            translate_key("ppo.eval_every", toml::Value::Integer(3)).0,
            "run.eval_every"
        );
        assert_eq!(
            translate_key("reward.c_g", toml::Value::Float(0.1)).0,
            "reward.c_g"
        );
        assert_eq!(
            translate_key("ppo.gamma.x", toml::Value::Float(0.1)).0,
            "algorithm.ppo.gamma.x"
        );
    }
}
