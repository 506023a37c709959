//! `dgv schema`: Print the wire layout of every message.

use super::Error;

/// The arguments of `dgv schema`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// As JSON (sizes, offsets, element types, shapes).
    #[arg(long)]
    pub json: bool,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    schema(args.json);
    Ok(())
}

fn schema(as_json: bool) {
    let types = dgv_ipc::layout::all();
    if as_json {
        let types: Vec<_> = types
            .iter()
            .map(|t| {
                serde_json::json!({
                    "rust_name": t.rust_name, "type_name": t.type_name, "size": t.size, "align": t.align,
                    "fields": t.fields.iter().map(|f| serde_json::json!({
                        "name": f.name, "offset": f.offset, "size": f.size, "element": f.element, "shape": f.shape,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let doc = serde_json::json!({"contract_version": dgv_ipc::CONTRACT_VERSION, "types": types});
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).expect("JSON of plain values")
        );
        return;
    }
    for t in types {
        println!(
            "{} ({}): {} bytes, align {}",
            t.rust_name, t.type_name, t.size, t.align
        );
        for f in t.fields {
            println!("  {:>6}  {:<28} {}{:?}", f.offset, f.name, f.element, f.shape);
        }
    }
}
