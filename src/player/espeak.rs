//! Text-to-speech through libespeak-ng (GPL-3, so behind the cargo feature `espeak`): the 22050 Hz
//! samples and the phonemes with their times, mapped from espeak's IPA onto our SAMPA inventory.
//!
//! The bindings are hand-written from `/usr/include/espeak-ng/speak_lib.h` (espeak-ng 1.51). The
//! library keeps global state and calls back on the calling thread in synchronous mode, so every
//! use goes through one mutex and the callback collects into a thread-local buffer.

use std::cell::RefCell;
use std::ffi::{c_char, c_int, c_short, c_uint, c_void, CStr, CString};
use std::sync::Mutex;

use std::path::PathBuf;

use crate::phonetics::{alphabet, Alphabet, Phone as TimedPhone, PhonemeScript};
use crate::sound::Sound;

mod ffi {
    use super::*;

    pub const AUDIO_OUTPUT_SYNCHRONOUS: c_int = 2;
    pub const INITIALIZE_PHONEME_EVENTS: c_int = 0x0001;
    pub const INITIALIZE_PHONEME_IPA: c_int = 0x0002;
    pub const INITIALIZE_DONT_EXIT: c_int = 0x8000;
    pub const POS_CHARACTER: c_int = 1;
    pub const CHARS_UTF8: c_uint = 1;
    pub const EVENT_LIST_TERMINATED: c_int = 0;
    pub const EVENT_PHONEME: c_int = 7;
    pub const EVENT_MSG_TERMINATED: c_int = 6;

    /// `union { int number; const char *name; char string[8]; } id` of `espeak_EVENT`.
    #[repr(C)]
    #[derive(Clone, Copy)]
    pub union EventId {
        pub number: c_int,
        pub name: *const c_char,
        pub string: [c_char; 8],
    }

    /// `espeak_EVENT`: six ints, a pointer, the union (40 bytes on 64-bit targets).
    #[repr(C)]
    pub struct Event {
        pub kind: c_int,
        pub unique_identifier: c_uint,
        pub text_position: c_int,
        pub length: c_int,
        /// Milliseconds from the start of the message.
        pub audio_position: c_int,
        pub sample: c_int,
        pub user_data: *mut c_void,
        pub id: EventId,
    }

    pub type SynthCallback = extern "C" fn(*mut c_short, c_int, *mut Event) -> c_int;

    extern "C" {
        pub fn espeak_Initialize(
            output: c_int,
            buflength: c_int,
            path: *const c_char,
            options: c_int,
        ) -> c_int;
        pub fn espeak_SetSynthCallback(cb: SynthCallback);
        pub fn espeak_SetVoiceByName(name: *const c_char) -> c_int;
        pub fn espeak_Synth(
            text: *const c_void,
            size: usize,
            position: c_uint,
            position_type: c_int,
            end_position: c_uint,
            flags: c_uint,
            unique_identifier: *mut c_uint,
            user_data: *mut c_void,
        ) -> c_int;
        pub fn espeak_Synchronize() -> c_int;
    }
}

/// What can go wrong with espeak-ng.
#[derive(Debug, thiserror::Error)]
pub enum EspeakError {
    #[error("espeak-ng could not start (is espeak-ng-data installed? scripts/setup installs it)")]
    Init,
    #[error("espeak-ng has no voice \"{0}\" (try fr or en; `espeak-ng --voices` lists them)")]
    Voice(String),
    #[error("the text contains a NUL byte")]
    Nul,
    #[error("espeak-ng failed to synthesise the text (error {0})")]
    Synth(i32),
    #[error("espeak-ng produced no sound for the text")]
    Empty,
}

/// Synthesised speech: the sound and its phones (SAMPA, with `_` for silences), covering the
/// whole sound from 0 to its end.
#[derive(Clone, Debug)]
pub struct Speech {
    pub pcm: Sound,
    pub phones: Vec<TimedPhone>,
    /// IPA symbols that had no entry in the table and were mapped by class.
    pub warnings: Vec<String>,
}

impl Speech {
    /// The native phoneme script of the speech (SAMPA), with `audio` as its sound file.
    pub fn script(&self, language: &str, audio: Option<PathBuf>) -> PhonemeScript {
        PhonemeScript {
            language: language.to_string(),
            alphabet: Alphabet::Sampa,
            audio,
            phones: self.phones.clone(),
        }
    }
}

/// The sample rate espeak-ng was initialised with; the lock serialises all use of the library.
static ESPEAK: Mutex<Option<u32>> = Mutex::new(None);

#[derive(Default)]
struct Collected {
    samples: Vec<i16>,
    /// (IPA, milliseconds from the start).
    phonemes: Vec<(String, i32)>,
}

thread_local! {
    static COLLECT: RefCell<Collected> = RefCell::new(Collected::default());
}

extern "C" fn on_synth(wav: *mut c_short, n: c_int, events: *mut ffi::Event) -> c_int {
    COLLECT.with(|c| {
        let mut c = c.borrow_mut();
        if !wav.is_null() && n > 0 {
            // SAFETY: espeak-ng passes `n` valid samples at `wav` for the duration of the call.
            let s = unsafe { std::slice::from_raw_parts(wav, n as usize) };
            c.samples.extend_from_slice(s);
        }
        let mut e = events;
        while !e.is_null() {
            // SAFETY: the list is terminated by an event of type LIST_TERMINATED.
            let ev = unsafe { &*e };
            if ev.kind == ffi::EVENT_LIST_TERMINATED || ev.kind == ffi::EVENT_MSG_TERMINATED {
                break;
            }
            if ev.kind == ffi::EVENT_PHONEME {
                // SAFETY: for phoneme events the union holds `string[8]`, zero-terminated unless
                // all 8 bytes are used.
                let bytes = unsafe { ev.id.string };
                let bytes: Vec<u8> = bytes
                    .iter()
                    .map(|&b| b as u8)
                    .take_while(|&b| b != 0)
                    .collect();
                let name = String::from_utf8_lossy(&bytes).into_owned();
                c.phonemes.push((name, ev.audio_position));
            }
            e = unsafe { e.add(1) };
        }
    });
    0
}

fn init(guard: &mut Option<u32>) -> Result<u32, EspeakError> {
    if let Some(rate) = *guard {
        return Ok(rate);
    }
    // SAFETY: plain C calls with valid arguments; serialised by the caller's lock.
    let rate = unsafe {
        ffi::espeak_Initialize(
            ffi::AUDIO_OUTPUT_SYNCHRONOUS,
            0,
            std::ptr::null(),
            ffi::INITIALIZE_PHONEME_EVENTS
                | ffi::INITIALIZE_PHONEME_IPA
                | ffi::INITIALIZE_DONT_EXIT,
        )
    };
    if rate <= 0 {
        return Err(EspeakError::Init);
    }
    unsafe { ffi::espeak_SetSynthCallback(on_synth) };
    *guard = Some(rate as u32);
    Ok(rate as u32)
}

/// Synthesises `text` with the voice (a language such as `fr`, `en`, `en-us`).
pub fn synthesize(text: &str, voice: &str) -> Result<Speech, EspeakError> {
    let mut guard = ESPEAK.lock().unwrap_or_else(|p| p.into_inner());
    let rate = init(&mut guard)?;
    let cvoice = CString::new(voice).map_err(|_| EspeakError::Nul)?;
    if unsafe { ffi::espeak_SetVoiceByName(cvoice.as_ptr()) } != 0 {
        return Err(EspeakError::Voice(voice.to_string()));
    }
    let ctext = CString::new(text).map_err(|_| EspeakError::Nul)?;
    COLLECT.with(|c| *c.borrow_mut() = Collected::default());
    let bytes = ctext.as_bytes_with_nul();
    let rc = unsafe {
        ffi::espeak_Synth(
            bytes.as_ptr() as *const c_void,
            bytes.len(),
            0,
            ffi::POS_CHARACTER,
            0,
            ffi::CHARS_UTF8,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
        )
    };
    if rc != 0 {
        return Err(EspeakError::Synth(rc));
    }
    unsafe { ffi::espeak_Synchronize() };
    let collected = COLLECT.with(|c| std::mem::take(&mut *c.borrow_mut()));
    drop(guard);
    if collected.samples.is_empty() {
        return Err(EspeakError::Empty);
    }
    let pcm = Sound::from_i16_mono(rate, &collected.samples);
    let lang = voice.split(['-', '_']).next().unwrap_or(voice);
    let (phones, warnings) = timed_phones(&collected.phonemes, pcm.duration(), lang);
    Ok(Speech {
        pcm,
        phones,
        warnings,
    })
}

/// Turns espeak's (IPA, onset ms) events into contiguous SAMPA phones over `0..duration`,
/// with silences where espeak reports pauses or nothing.
fn timed_phones(
    events: &[(String, i32)],
    duration: f64,
    lang: &str,
) -> (Vec<TimedPhone>, Vec<String>) {
    let mut warnings = Vec::new();
    let mut onsets: Vec<(String, f64)> = Vec::new();
    for (ipa, ms) in events {
        let t = (*ms as f64 / 1000.0).clamp(0.0, duration);
        let phone = match ipa_to_sampa(ipa, lang) {
            Mapped::Known(p) => p,
            Mapped::ByClass(p) => {
                let w =
                    format!("espeak phoneme [{ipa}] is not in the {lang} table; shown as [{p}]");
                if !warnings.contains(&w) {
                    log::warn!("{w}");
                    warnings.push(w);
                }
                p
            }
            Mapped::Skip => continue,
        };
        // Two events at one instant (espeak marks word boundaries that way): the later wins.
        if let Some(last) = onsets.last_mut() {
            if (last.1 - t).abs() < 1e-9 {
                *last = (phone, t);
                continue;
            }
        }
        // Merge repeated silences.
        if phone == "_" && onsets.last().is_some_and(|l| l.0 == "_") {
            continue;
        }
        onsets.push((phone, t));
    }
    if onsets.first().is_none_or(|f| f.1 > 0.0) {
        if onsets.first().is_some_and(|f| f.0 == "_") {
            onsets[0].1 = 0.0;
        } else {
            onsets.insert(0, ("_".to_string(), 0.0));
        }
    }
    let mut phones: Vec<TimedPhone> = Vec::with_capacity(onsets.len());
    for (i, (p, t)) in onsets.iter().enumerate() {
        let end = onsets.get(i + 1).map_or(duration, |n| n.1);
        if end > *t {
            phones.push(TimedPhone {
                phone: p.clone(),
                start: *t,
                end,
            });
        }
    }
    (phones, warnings)
}

enum Mapped {
    Known(String),
    ByClass(String),
    Skip,
}

/// Maps one espeak IPA phoneme name to SAMPA (French SAMPA for `fr`, English SAMPA for `en`).
fn ipa_to_sampa(ipa: &str, lang: &str) -> Mapped {
    // A switch of language for a foreign word (`(en)` before "whisky" in French, `(fr)` after
    // it) is not a phone.
    if ipa.len() >= 3 && ipa.starts_with('(') && ipa.ends_with(')') {
        return Mapped::Skip;
    }
    // Stress, syllable and tie marks carry no articulation of their own.
    let clean: String = ipa
        .chars()
        .filter(|c| {
            !matches!(
                c,
                'ˈ' | 'ˌ' | '\u{200d}' | '\u{361}' | '\u{35c}' | '.' | '-' | '\u{329}' | '\u{30d}'
            )
        })
        .collect();
    if clean.is_empty() || clean == "_" || clean.chars().all(|c| c == '_' || c == ':') {
        return if ipa.contains('_') || clean.is_empty() && !ipa.is_empty() {
            Mapped::Known("_".into())
        } else {
            Mapped::Skip
        };
    }
    if let Some(s) = alphabet::ipa_phone_to_sampa(&clean, lang) {
        return Mapped::Known(s);
    }
    // Without length or secondary marks.
    let base: String = clean
        .chars()
        .filter(|c| !matches!(c, 'ː' | 'ˑ' | '\u{325}' | '\u{32a}' | 'ʰ' | 'ʲ' | 'ʷ'))
        .collect();
    if let Some(s) = alphabet::ipa_phone_to_sampa(&base, lang) {
        return Mapped::Known(s);
    }
    Mapped::ByClass(alphabet::by_class(&base).to_string())
}

/// The espeak-ng version string (for reports).
pub fn version() -> String {
    extern "C" {
        fn espeak_Info(path_data: *mut *const c_char) -> *const c_char;
    }
    let _guard = ESPEAK.lock().unwrap_or_else(|p| p.into_inner());
    // SAFETY: returns a static string; may be called before initialisation.
    let p = unsafe { espeak_Info(std::ptr::null_mut()) };
    if p.is_null() {
        return "unknown".into();
    }
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phones_of(s: &Speech) -> Vec<&str> {
        s.phones
            .iter()
            .map(|p| p.phone.as_str())
            .filter(|p| *p != "_")
            .collect()
    }

    #[test]
    fn event_struct_matches_the_c_layout() {
        assert_eq!(std::mem::size_of::<ffi::Event>(), 40);
        assert_eq!(std::mem::offset_of!(ffi::Event, audio_position), 16);
        assert_eq!(std::mem::offset_of!(ffi::Event, id), 32);
    }

    #[test]
    fn bonjour_in_french() {
        let s = synthesize("bonjour", "fr").unwrap();
        assert_eq!(s.pcm.rate, 22050);
        assert_eq!(phones_of(&s), ["b", "o~", "Z", "u", "R"], "{:?}", s.phones);
        assert!(s
            .phones
            .windows(2)
            .all(|w| w[0].end == w[1].start && w[0].start < w[1].start));
        assert_eq!(s.phones[0].start, 0.0);
        let end = s.phones.last().unwrap().end;
        assert!(
            (end - s.pcm.duration()).abs() < 1e-9,
            "{end} vs {}",
            s.pcm.duration()
        );
        assert!(
            s.pcm.duration() > 0.3 && s.pcm.duration() < 2.0,
            "{}",
            s.pcm.duration()
        );
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    }

    #[test]
    fn english_sentence_maps_every_phoneme() {
        let s = synthesize("the thin church judge sang", "en").unwrap();
        let p = phones_of(&s);
        for want in ["D", "T", "tS", "dZ", "N"] {
            assert!(p.contains(&want), "{want} missing from {p:?}");
        }
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    }

    #[test]
    fn unknown_voice_is_an_error() {
        let e = synthesize("x", "no-such-voice-xx").unwrap_err();
        assert!(e.to_string().contains("no-such-voice-xx"));
    }

    #[test]
    fn unknown_ipa_maps_by_class_with_a_warning() {
        let (p, w) = timed_phones(&[("ɸ".into(), 0), ("a".into(), 100)], 0.3, "fr");
        assert_eq!(p[0].phone, "p");
        assert_eq!(p[1].phone, "a");
        assert_eq!(w.len(), 1);
    }

    /// Sentences, pangrams and word lists in German, Spanish, Italian, French and English that
    /// use each language's typical and rarer sounds (diphthongs, geminates, syllabic consonants,
    /// foreign words): every phone espeak-ng emits maps to a phoneme with a target, none by class.
    #[test]
    fn five_languages_map_every_phoneme() {
        let table = crate::phonetics::TargetTable::default_speaker();
        for (voice, text) in [
            ("de", "Guten Morgen, ich möchte zwei Brötchen und eine Tasse Kaffee. Die Bücher über Physik sind schön, aber teuer. Pfeffer, Zucker, Straße, Eichhörnchen, Quatsch, Flüsse, Hände, Öl, Äpfel, Jahr, ach so, richtig, Hund."),
            ("es", "Buenos días, quiero un café con leche. El perro corre por la calle, y la niña juega con el gato. Mañana llueve, zapato, jamón, guerra, agua, hielo, yo, chico, ciudad."),
            ("it", "Buongiorno, vorrei un caffè e una pizza. Gli gnocchi sono buoni, la famiglia mangia insieme. Zucchero, ciao, scena, sciarpa, pesce, bello, aglio, cuore, ragazzo, figlio, gelato."),
            // Pangrams and words that use each language's rarer sounds and loanwords.
            ("de", "Zwölf Boxkämpfer jagen Viktor quer über den großen Sylter Deich. Falsches Üben von Xylophonmusik quält jeden größeren Zwerg. Chemie, Chor, Genie, Journal, Restaurant, Garage, Orange, Sauerstoff, Teufel, Euro, Häuser, Mädchen, Käse, ihr, Uhr, Bier, Tür, hören, gehen, sehen, Büro, Milch, Kirche, Licht, lachen, Buch, Pferd, Katze, singen, Bank, Vogel, Wasser, Thron, Rhythmus."),
            ("es", "El veloz murciélago hindú comía feliz cardillo y kiwi. La cigüeña tocaba el saxofón detrás del palenque de paja. Exacto, taxi, México, Xavier, hueso, huevo, whisky, pingüino, año, llave, rey, hoy, muy, auto, peine, boina, fuego, jefe, gente, giro, ñu, chancla, leyenda."),
            ("it", "Quel vituperabile xenofobo zelante assaggia il whisky ed esclama: alleluja! Pranzo d'acqua fa volti sghembi. Gnomo, sciame, chiesa, ghiaccio, maglia, ghianda, azzurro, mezzo, pazzo, jeans, yogurt, uova, fiume, aiuola, poi, mai, lei, più, questo, quando, treno, ruota."),
            ("fr", "Portez ce vieux whisky au juge blond qui fume. Voyez le brick géant que j'examine près du wharf. Un bon vin blanc, brun, lundi, parfum, oignon, agneau, camping, feuille, soleil, paille, huit, lui, oui, nuit, pied, yeux, œuf, peur, deux, jeu, sœur, fête, thé, fille, chose, garçon, jardin, hier."),
            ("en", "The quick brown fox jumps over the lazy dog. Sphinx of black quartz, judge my vow. Thin, this, measure, vision, church, judge, sing, thing, yes, wet, red, hat, cure, pure, hair, here, tour, boy, buy, now, go, day, bird, about, cup, cot, caught, father, cat, kit, feet, put, food, bottle, button."),
        ] {
            let s = synthesize(text, voice).unwrap();
            assert!(s.warnings.is_empty(), "{voice}: {:?}", s.warnings);
            for p in phones_of(&s) {
                let diphthong = crate::phonetics::inventory::info(p).is_some_and(|i| i.parts.is_some());
                assert!(
                    p == "_" || diphthong || table.map.contains_key(p),
                    "{voice}: no target for {p}"
                );
            }
        }
    }
}
